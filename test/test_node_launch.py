"""launch/simulator.launch.py: a LaunchDescription where launch_ros exists, one clear error where not."""
import importlib.util
from pathlib import Path

import pytest

LAUNCH_FILE = Path(__file__).resolve().parents[1] / 'launch' / 'simulator.launch.py'


def _load():
    spec = importlib.util.spec_from_file_location('simulator_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _have_launch_ros():
    try:
        return importlib.util.find_spec('launch_ros') is not None \
            and importlib.util.find_spec('launch') is not None
    except ValueError:
        return False


@pytest.mark.colcon
def test_launch_file_builds_a_description_or_says_what_is_missing():
    if _have_launch_ros():
        from launch import LaunchDescription
        description = _load().generate_launch_description()
        assert isinstance(description, LaunchDescription)
        names = {getattr(e, 'name', None) for e in description.entities}
        assert {'params_file', 'namespace', 'terrain', 'record', 'use_sim_time'} <= names
    else:
        with pytest.raises(ImportError, match='needs the ROS 2 packages launch and launch_ros'):
            _load()


def test_parameters_file_matches_the_declared_parameters():
    import yaml
    from terrasim_ros.node import PARAMETERS
    data = yaml.safe_load((LAUNCH_FILE.parents[1] / 'config' / 'simulator.yaml').read_text())
    params = data['terrasim']['ros__parameters']
    declared = {name: default for name, default, _ in PARAMETERS}
    assert set(params) <= set(declared)
    for name, value in params.items():
        if declared[name] is not None:
            assert type(value) is type(declared[name]), name


def test_use_sim_time_is_declared_where_the_docstring_advertises_it():
    # readable without launch_ros: the advertised argument must be declared and passed on
    text = LAUNCH_FILE.read_text()
    assert 'use_sim_time:=' in text
    assert "DeclareLaunchArgument('use_sim_time'" in text
    assert "'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time')" in text
