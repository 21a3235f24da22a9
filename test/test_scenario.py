"""Scenario files: parsing, one test per kind of error, schedules and the goal driver."""
import math
import textwrap

import numpy as np
import pytest

from terrasim_ros.core import scenario as sc
from terrasim_ros.core.scenario import ScenarioError


@pytest.fixture
def files(tmp_path):
    """A directory with a stand-in rover and soil file (parsing only checks that they exist)."""
    (tmp_path / 'r.yaml').write_text('name: r\n')
    (tmp_path / 's.yaml').write_text('name: s\n')
    return tmp_path


BASE = """\
rover: ./r.yaml
soil: ./s.yaml
terrain: flat
duration: 4.0
inputs:
  schedule:
    - duration: 1.0
      body_twist: {vx: 0.1, wz: 0.0}
    - wheel_speeds: 2.0
      external_force: [-10, 0, 0]
"""


def write(files, text, name='scn.yaml'):
    path = files / name
    path.write_text(textwrap.dedent(text))
    return path


def load(files, text):
    return sc.load_scenario(write(files, text))


def expect_error(files, text, key, fragment=''):
    path = write(files, text)
    with pytest.raises(ScenarioError) as info:
        sc.load_scenario(path)
    err = info.value
    assert err.key == key, str(err)
    assert err.source == str(path)
    assert str(path) in str(err) and key in str(err)
    assert fragment in str(err)
    return err


def test_minimal_file_and_defaults(files):
    s = load(files, BASE)
    assert s.name == 'scn'
    assert s.rover == str(files / 'r.yaml') and s.soil == str(files / 's.yaml')
    assert s.terrain == 'flat'
    assert s.initial_pose == sc.Pose2D(0.0, 0.0, 0.0)
    assert s.dt is None and s.publish_rate == sc.DEFAULT_PUBLISH_RATE
    assert s.experiment is None
    sched = s.inputs
    assert isinstance(sched, sc.Schedule)
    assert sched.start_times() == (0.0, 1.0)
    assert sched.end_time() == math.inf
    assert sched.inputs_at(0.5).body_twist == (0.1, 0.0)
    later = sched.inputs_at(3.0)
    assert later.wheel_speeds == 2.0 and later.external_force == (-10.0, 0.0, 0.0)
    np.testing.assert_array_equal(later.wheel_speed_array(4), [2.0] * 4)
    np.testing.assert_array_equal(later.steering_array(2), [0.0, 0.0])


def test_full_file(files):
    s = load(files, """\
        name: full-1
        description: every key
        rover: ./r.yaml
        soil: ./s.yaml
        terrain: slope:6
        initial_pose: {x: 0.5, y: -0.25, yaw_deg: 45}
        duration: 3
        dt: 0.001
        publish_rate: 100
        inputs:
          driver:
            goal: {x: 5, y: 5}
            speed: 0.05
            tolerance: 0.2
            heading_gain: 2.0
            max_turn_rate: 0.3
            stop_at_goal: false
            external_force: [1, 2, 3]
        experiment:
          kind: slope_climb
          slopes_deg: [0, 3]
          steady_from: 1.5
        """)
    assert s.name == 'full-1' and s.description == 'every key'
    assert s.initial_pose.yaw == pytest.approx(math.pi / 4)
    assert (s.dt, s.publish_rate, s.duration) == (0.001, 100.0, 3.0)
    d = s.inputs
    assert d == sc.GoalDriver(goal=(5.0, 5.0), speed=0.05, tolerance=0.2, heading_gain=2.0,
                              max_turn_rate=0.3, stop_at_goal=False,
                              external_force=(1.0, 2.0, 3.0))
    assert s.experiment == sc.ExperimentSpec('slope_climb', (0.0, 3.0), 1.5)


def test_shipped_scenarios_parse():
    from terrasim_ros.paths import config_dir
    paths = sorted((config_dir() / 'scenarios').glob('*.yaml'))
    names = {p.stem for p in paths}
    if not {'quick', 'drawbar_pull', 'slope_climb', 'rough_terrain'} <= names:
        pytest.skip('shipped scenarios not all present yet')
    rovers_present = (config_dir() / 'rovers' / 'el_dorado_ii.yaml').is_file()
    if not rovers_present:
        pytest.skip('el_dorado_ii rover not present yet')
    for p in paths:
        s = sc.load_scenario(p)
        assert s.name == p.stem
    assert sc.load_scenario('drawbar_pull').experiment.kind == 'drawbar_pull'


# ------------------------------------------------------------------ one test per error kind

def test_error_file_not_found(tmp_path):
    with pytest.raises(ScenarioError, match='not found|no scenario'):
        sc.load_scenario(tmp_path / 'missing.yaml')


def test_error_yaml_syntax(files):
    err = expect_error(files, 'rover: [unclosed\n', '')
    assert 'invalid YAML' in str(err)


def test_error_duplicate_key(files):
    err = expect_error(files, BASE + 'duration: 5\n', '')
    assert 'duplicate key' in str(err) and 'duration' in str(err)


def test_error_top_level_not_mapping(files):
    expect_error(files, '- 1\n- 2\n', '<top level>', 'mapping')


def test_error_unknown_top_key(files):
    expect_error(files, BASE + 'durration: 5\n', 'durration', 'unknown key')


def test_error_unknown_nested_key(files):
    text = BASE.replace('body_twist: {vx: 0.1, wz: 0.0}', 'body_twist: {vx: 0.1, vy: 0.0}')
    expect_error(files, text, 'inputs.schedule[0].body_twist.vy', 'unknown key')


def test_error_unknown_segment_key(files):
    text = BASE.replace('wheel_speeds: 2.0', 'wheel_speed: 2.0')
    expect_error(files, text, 'inputs.schedule[1].wheel_speed', 'unknown key')


def test_error_missing_required(files):
    text = BASE.replace('terrain: flat\n', '')
    expect_error(files, text, 'terrain', 'missing')


def test_error_wrong_type(files):
    expect_error(files, BASE.replace('duration: 4.0', 'duration: four'), 'duration',
                 'must be a number')


def test_error_bool_is_not_a_number(files):
    expect_error(files, BASE.replace('duration: 4.0', 'duration: true'), 'duration',
                 'must be a number')


def test_error_non_finite(files):
    expect_error(files, BASE.replace('vx: 0.1', 'vx: .nan'),
                 'inputs.schedule[0].body_twist.vx', 'finite')


def test_error_non_positive(files):
    expect_error(files, BASE.replace('duration: 4.0', 'duration: -1'), 'duration', '> 0')


def test_error_dt_longer_than_duration(files):
    expect_error(files, BASE.replace('duration: 4.0', 'duration: 0.001\ndt: 0.002'), 'dt',
                 'longer than the duration')


def test_error_dt_too_large(files):
    # the stable step range (issue 13): dt in [1e-4, 0.02] s
    expect_error(files, BASE + 'dt: 0.5\n', 'dt', '<= 0.02')
    expect_error(files, BASE + 'dt: 0.03\n', 'dt', '<= 0.02')
    expect_error(files, BASE + 'dt: 1.0e-12\n', 'dt', '>= 0.0001')


def test_error_publish_rate_faster_than_physics(files):
    expect_error(files, BASE + 'dt: 0.01\npublish_rate: 200\n', 'publish_rate',
                 'faster than the physics')


def test_error_unknown_rover(files):
    expect_error(files, BASE.replace('./r.yaml', 'no_such_rover_xyz'), 'rover',
                 'no_such_rover_xyz')


def test_error_missing_soil_file(files):
    expect_error(files, BASE.replace('./s.yaml', './nope.yaml'), 'soil')


def test_error_bad_generator_spec(files):
    expect_error(files, BASE.replace('terrain: flat', 'terrain: random:abc'), 'terrain')


def test_error_slope_too_steep(files):
    expect_error(files, BASE.replace('terrain: flat', 'terrain: slope:75'), 'terrain',
                 '(-60, 60)')


def test_error_missing_dem_file(files):
    expect_error(files, BASE.replace('terrain: flat', 'terrain: ./dem_missing.asc'),
                 'terrain', 'not found')


def test_dem_path_relative_to_file(files):
    (files / 'dem.asc').write_text('placeholder')
    s = load(files, BASE.replace('terrain: flat', 'terrain: dem.asc'))
    assert s.terrain == str(files / 'dem.asc')


def test_error_yaw_twice(files):
    expect_error(files, BASE + 'initial_pose: {yaw: 1, yaw_deg: 45}\n',
                 'initial_pose.yaw_deg', 'not both')


def test_error_inputs_both(files):
    text = BASE + '  driver: {goal: {x: 1, y: 1}, speed: 0.1}\n'
    expect_error(files, text, 'inputs', 'exactly one')


def test_error_inputs_neither(files):
    expect_error(files, BASE.split('inputs:')[0] + 'inputs: {}\n', 'inputs', 'exactly one')


def test_error_empty_schedule(files):
    expect_error(files, BASE.split('inputs:')[0] + 'inputs: {schedule: []}\n',
                 'inputs.schedule', 'at least one')


def test_error_segment_duration_missing_not_last(files):
    text = BASE.replace('    - duration: 1.0\n      body_twist', '    - body_twist')
    expect_error(files, text, 'inputs.schedule[0].duration', 'every segment but the last')


def test_error_twist_and_wheels(files):
    text = BASE.replace('      body_twist: {vx: 0.1, wz: 0.0}',
                        '      body_twist: {vx: 0.1}\n      wheel_speeds: 1')
    expect_error(files, text, 'inputs.schedule[0].wheel_speeds', 'not both')


def test_error_steering_with_twist(files):
    text = BASE.replace('      body_twist: {vx: 0.1, wz: 0.0}',
                        '      body_twist: {vx: 0.1}\n      steering: [0.1]')
    expect_error(files, text, 'inputs.schedule[0].steering', 'body_twist')


def test_error_force_length(files):
    expect_error(files, BASE.replace('[-10, 0, 0]', '[-10, 0]'),
                 'inputs.schedule[1].external_force', '3 elements')


def test_error_vector_element(files):
    expect_error(files, BASE.replace('[-10, 0, 0]', '[-10, x, 0]'),
                 'inputs.schedule[1].external_force[1]', 'number')


def test_error_driver_missing_goal_coordinate(files):
    text = BASE.split('inputs:')[0] + 'inputs:\n  driver: {goal: {x: 1}, speed: 0.1}\n'
    expect_error(files, text, 'inputs.driver.goal.y', 'missing')


def test_error_driver_bool(files):
    text = BASE.split('inputs:')[0] + ('inputs:\n  driver: {goal: {x: 1, y: 1}, speed: 0.1, '
                                       'stop_at_goal: 1}\n')
    expect_error(files, text, 'inputs.driver.stop_at_goal', 'true or false')


def test_error_bad_name(files):
    expect_error(files, BASE + 'name: "a b/c"\n', 'name', 'letters')


def test_error_experiment_kind(files):
    expect_error(files, BASE + 'experiment: {kind: drift}\n', 'experiment.kind', 'unknown')


def test_error_experiment_foreign_parameter(files):
    expect_error(files, BASE + 'experiment: {kind: slope_climb, slopes_deg: [0], '
                 'resistance: [1]}\n', 'experiment.resistance', 'not a parameter')


def test_error_experiment_missing_values(files):
    expect_error(files, BASE + 'experiment: {kind: drawbar_pull}\n',
                 'experiment.resistance', 'required')


def test_error_experiment_negative_resistance(files):
    expect_error(files, BASE + 'experiment: {kind: drawbar_pull, resistance: [0, -10]}\n',
                 'experiment.resistance', '>= 0')


def test_error_steady_from_after_end(files):
    expect_error(files, BASE + 'experiment: {kind: drawbar_pull, resistance: [0], '
                 'steady_from: 9}\n', 'experiment.steady_from', 'before the end')


def test_error_wheel_count_against_rover(files):
    s = load(files, BASE.replace('wheel_speeds: 2.0', 'wheel_speeds: [1, 2, 3]'))
    with pytest.raises(ScenarioError) as info:
        sc.check_against_rover(s, n_wheels=4, n_steering=0)
    assert info.value.key == 'inputs.schedule[1].wheel_speeds'
    sc.check_against_rover(s, n_wheels=3, n_steering=0)


def test_error_steering_count_against_rover(files):
    s = load(files, BASE.replace('wheel_speeds: 2.0', 'wheel_speeds: 1\n      steering: [0.1]'))
    with pytest.raises(ScenarioError) as info:
        sc.check_against_rover(s, n_wheels=4, n_steering=2)
    assert info.value.key == 'inputs.schedule[1].steering'


def test_scenario_error_is_value_error():
    assert issubclass(ScenarioError, ValueError)


# ------------------------------------------------------------------ schedules

def test_schedule_boundaries_and_after_end():
    segs = (sc.Segment(1.0, sc.Inputs(wheel_speeds=1.0)),
            sc.Segment(0.5, sc.Inputs(body_twist=(0.2, 0.1))))
    s = sc.Schedule(segs)
    assert s.start_times() == (0.0, 1.0)
    assert s.end_time() == 1.5
    assert s.boundaries(10.0) == (1.0, 1.5)
    assert s.boundaries(1.2) == (1.0,)
    assert s.inputs_at(0.0).wheel_speeds == 1.0
    assert s.inputs_at(0.999999).wheel_speeds == 1.0
    assert s.inputs_at(1.0).body_twist == (0.2, 0.1)   # half-open segments
    after = s.inputs_at(1.5)
    assert after == sc.STOP and after.external_force == (0.0, 0.0, 0.0)


def test_inputs_arrays_validate_length():
    with pytest.raises(ValueError):
        sc.Inputs(wheel_speeds=(1.0, 2.0)).wheel_speed_array(4)
    with pytest.raises(ValueError):
        sc.Inputs(body_twist=(0.0, 0.0)).wheel_speed_array(4)
    with pytest.raises(ValueError):
        sc.Inputs(wheel_speeds=1.0, steering=(0.1,)).steering_array(2)


# ------------------------------------------------------------------ driver and angles

def test_wrap_angle_range_and_identity():
    rng = np.random.default_rng(1)
    for a in rng.uniform(-50, 50, 200):
        w = sc.wrap_angle(a)
        assert -math.pi < w <= math.pi
        assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-12)
        assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-12)
    assert sc.wrap_angle(math.pi) == pytest.approx(math.pi)
    assert sc.wrap_angle(-math.pi) == pytest.approx(math.pi)


def test_yaw_of_quaternion_matches_rpy_helpers():
    from terrasim_ros.core.spatial import quat_from_rpy
    rng = np.random.default_rng(2)
    for roll, pitch, yaw in rng.uniform([-0.5, -0.5, -3.1], [0.5, 0.5, 3.1], (50, 3)):
        q = quat_from_rpy(roll, pitch, yaw)
        assert sc.yaw_of_quaternion(q) == pytest.approx(yaw, abs=1e-12)


def test_driver_points_at_goal():
    d = sc.GoalDriver(goal=(5.0, 5.0), speed=0.1, heading_gain=1.0, max_turn_rate=0.5)
    # facing the goal exactly: full speed, no turn
    i = d.command(0.5, 0.5, math.pi / 4)
    assert i.body_twist == pytest.approx((0.1, 0.0), abs=1e-12)
    assert not i.goal_reached
    # goal to the left by 0.2 rad: turn left proportionally, slow by cos
    i = d.command(0.5, 0.5, math.pi / 4 - 0.2)
    assert i.body_twist[1] == pytest.approx(0.2)
    assert i.body_twist[0] == pytest.approx(0.1 * math.cos(0.2))
    # goal behind: saturated turn, no forward motion
    i = d.command(0.5, 0.5, math.pi / 4 + math.pi - 0.1)
    assert i.body_twist == pytest.approx((0.0, -0.5))
    # heading error is wrapped across +-pi
    assert d.heading_error(0.0, 0.0, math.radians(45) + 2 * math.pi) == pytest.approx(0.0)


def test_driver_reaches_goal_in_kinematic_simulation():
    """Integrating unicycle kinematics under the driver converges to the goal."""
    d = sc.GoalDriver(goal=(2.0, -1.0), speed=0.2, tolerance=0.05)
    x, y, yaw, dt = 0.0, 0.0, 2.0, 0.02
    for _ in range(5000):
        i = d.command(x, y, yaw)
        if i.goal_reached:
            break
        vx, wz = i.body_twist
        x += vx * math.cos(yaw) * dt
        y += vx * math.sin(yaw) * dt
        yaw += wz * dt
    assert i.goal_reached and i.body_twist == (0.0, 0.0)
    assert math.hypot(x - 2.0, y + 1.0) <= 0.05
