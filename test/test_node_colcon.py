"""The ``simulator`` executable installed by ``colcon build`` starts and serves."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

rclpy = pytest.importorskip('rclpy')

from std_srvs.srv import Trigger  # noqa: E402

from terrasim_ros.node_harness import NodeProcess, Probe, wait_ready  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]


def test_colcon_installed_simulator_starts_and_serves(tmp_path, ros_env):
    colcon = Path(sys.prefix) / 'bin' / 'colcon'
    if not colcon.exists():
        colcon = shutil.which('colcon')
        if colcon is None:
            pytest.skip('colcon is not installed')
    src = tmp_path / 'ws' / 'src'
    src.mkdir(parents=True)
    (src / 'terrasim_ros').symlink_to(REPO)
    build, install = tmp_path / 'build', tmp_path / 'install'
    env = dict(ros_env)
    env['PATH'] = f'{Path(sys.prefix) / "bin"}{os.pathsep}{env.get("PATH", "")}'
    done = subprocess.run(
        [str(colcon), 'build', '--base-paths', str(src), '--build-base', str(build),
         '--install-base', str(install), '--packages-select', 'terrasim_ros'],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    exe = install / 'terrasim_ros' / 'lib' / 'terrasim_ros' / 'simulator'
    assert exe.is_file() and os.access(exe, os.X_OK)
    share = install / 'terrasim_ros' / 'share' / 'terrasim_ros'
    assert (share / 'config' / 'simulator.yaml').is_file()
    assert (share / 'launch' / 'simulator.launch.py').is_file()
    site = next((install / 'terrasim_ros' / 'lib').glob('python3*/site-packages'))
    run_env = dict(ros_env)
    run_env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [str(install / 'terrasim_ros'), sys.prefix])
    run_env['PYTHONPATH'] = os.pathsep.join(
        p for p in (str(site), run_env.get('PYTHONPATH', '')) if p)
    proc = NodeProcess({'terrain': 'flat'}, command=[str(exe)], env=run_env,
                       log=tmp_path / 'node.log').start()
    probe = Probe('terrasim_colcon_probe')
    try:
        wait_ready(probe, proc, timeout=300)
        res = probe.call(Trigger, 'reset')
        assert res.success, res.message
    finally:
        probe.close()
        assert proc.stop() == 0, proc.output()[-3000:]
