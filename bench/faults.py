"""Fault campaign against the simulator node (issue 13): a benchmark, not a timed test.

Starts the node (``python -m terrasim_ros.node``, flat terrain, real-time
factor 1, test hooks on) and, while watching ``/clock``, throws at it:

- bad maps of each kind through ``~/load_dem`` (missing, empty URL, bad
  scheme, a 1e308 cell, NaN, a truncated PNG, a header over the cell cap, a
  duplicate sidecar key, garbage bytes, a height spike under a wheel);
- a run-time record toggle onto bad directories (``record:=true`` and
  ``~/set_recording``);
- a filling disk (a 4 MiB tmpfs as record_dir, where it can be mounted);
- SimulationErrors provoked through the test hook
  (``~/test/inject_simulation_error``), with ``auto_reset`` and with ``~/reset``;
- absurd commands (1e308, NaN, wrong lengths) and poses (1e15 m).

Then it checks that the node is still simulating (alive, ``/clock``
advancing).  Per fault one line; the last line is exactly::

    faults tried=<n> node_alive=<yes|no> clock_gaps_over_1s=<k>

``clock_gaps_over_1s`` counts gaps of more than 1 s of wall time between
consecutive ``/clock`` messages while the node was meant to be running (the
error state before ``~/reset`` halts ``/clock`` by design: such a gap is
printed but not counted).
Run: ``.venv/bin/python bench/faults.py`` (DDS kept local as in the Makefile).
"""
from __future__ import annotations

import os
import random
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 232)))
_profile = str(REPO / 'config' / 'fastdds_udp_localhost.xml')
os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = _profile
os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] = _profile
os.environ.setdefault('ROS_LOG_DIR', str(REPO / 'build' / 'ros_log'))
if sys.prefix not in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
    os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join(
        p for p in (sys.prefix, os.environ.get('AMENT_PREFIX_PATH', '')) if p)
os.environ['TERRASIM_TEST_HOOKS'] = '1'

from terrasim_ros.node_faults import INJECT_SERVICE  # noqa: E402
from terrasim_ros.node_harness import NodeProcess, Probe, wait_ready  # noqa: E402


def _png(path, w, h, rows):
    def chunk(kind, data):
        return (struct.pack('>I', len(data)) + kind + data
                + struct.pack('>I', zlib.crc32(kind + data) & 0xffffffff))
    png = (b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', w, h, 8, 0, 0, 0, 0))
           + chunk(b'IDAT', zlib.compress((b'\0' + bytes(w)) * rows)) + chunk(b'IEND', b''))
    path.write_bytes(png)
    side = path.with_suffix('.yaml')
    side.write_text(f'image: {path.name}\nresolution: 0.05\norigin: [-5.0, -5.0, 0.0]\n'
                    'min_height: 0.0\nmax_height: 1.0\n')
    return side


def bad_maps(d: Path) -> list:
    """(label, url) of bad maps, one per kind."""
    asc = 'ncols 4\nnrows 4\nxllcorner -1\nyllcorner -1\ncellsize 1\n'
    (d / 'big.asc').write_text(asc + '0 0 0 0\n0 1e308 0 0\n0 0 0 0\n0 0 0 0\n')
    (d / 'nan.asc').write_text(asc + '0 0 0 0\n0 nan 0 0\n0 0 0 0\n0 0 0 0\n')
    (d / 'garbage.npz').write_bytes(os.urandom(4096))
    dup = _png(d / 'dup.png', 40, 40, 40)
    dup.write_text(dup.read_text() + 'resolution: 0.1\n')
    # a 20 m spike under the front-left wheel of the rover at rest at (0, 0)
    import numpy as np
    h = np.zeros((201, 201))
    h[int(round((0.26 + 4.0) / 0.04)), int(round((0.24 + 4.0) / 0.04))] = 1.0e6
    np.savez(d / 'spike.npz', heights=h, resolution=0.04, origin=np.array([-4.0, -4.0]))
    return [('missing file', str(d / 'missing.asc')), ('empty url', ''),
            ('bad scheme', 'http://example.com/map.yaml'), ('1e308 cell', str(d / 'big.asc')),
            ('NaN cell', str(d / 'nan.asc')),
            ('truncated PNG', str(_png(d / 'short.png', 4000, 4000, 3))),
            ('over the cell cap', str(_png(d / 'bomb.png', 60000, 60000, 1))),
            ('duplicate sidecar key', str(dup)), ('garbage bytes', str(d / 'garbage.npz')),
            ('spike under a wheel', str(d / 'spike.npz'))]


class Campaign:
    def __init__(self, probe, proc):
        self.probe, self.proc = probe, proc
        self.tried = 0
        self.starts = []         # (monotonic start time, label) of each fault
        self.halts = []          # (t0, t1): the error state halts /clock by design

    def fault(self, label, func):
        self.tried += 1
        self.starts.append((time.monotonic(), label))
        try:
            outcome = func()
        except Exception as exc:  # noqa: BLE001 - a failed call is an outcome too
            outcome = f'call failed: {type(exc).__name__}: {exc}'
        print(f'  {self.tried:3d} {label}: {outcome}', flush=True)

    def call(self, srv, name, req=None, timeout=60.0):
        return self.probe.call(srv, name, req, timeout)

    def status(self):
        from diagnostic_msgs.msg import DiagnosticStatus  # noqa: F401
        msg = self.probe.last('/diagnostics')
        if msg is None:
            return None, {}
        for st in msg.status:
            if st.name.endswith(': simulator'):
                return st, {kv.key: kv.value for kv in st.values}
        return None, {}

    def wait_value(self, key, predicate, timeout=90.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            _, v = self.status()
            if key in v and predicate(v[key]):
                return v[key]
            time.sleep(0.05)
        return None


def main() -> int:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from nav_msgs.srv import LoadMap
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import SetBool, Trigger

    work = Path(tempfile.mkdtemp(prefix='terrasim_faults_'))
    log = work / 'node.log'
    proc = NodeProcess({'terrain': 'flat', 'real_time_factor': 1.0,
                        'record_dir': str(work / 'bags')}, log=log).start()
    probe = Probe('terrasim_faults_probe')
    mnt = None
    alive = False
    gaps = 0
    c = None
    try:
        wait_ready(probe, proc, timeout=120.0)
        probe.subscribe('/diagnostics', DiagnosticArray)
        c = Campaign(probe, proc)
        inject = INJECT_SERVICE.lstrip('~/')
        print(f'node up; fault campaign (work dir {work})', flush=True)

        for label, url in bad_maps(work):
            c.fault(f'load_dem {label}', lambda url=url: (
                f'result {c.call(LoadMap, "load_dem", LoadMap.Request(map_url=url)).result}'))

        a_file = work / 'a_file'
        a_file.write_text('x')
        for bad in (str(a_file), str(a_file / 'sub'), '/proc/terrasim_bags'):
            def by_param(bad=bad):
                r = probe.set_parameters({'record_dir': bad, 'record': True})
                return 'rejected: ' + ' '.join(x.reason for x in r if not x.successful)[:100]
            c.fault(f'record:=true onto {bad}', by_param)
            c.fault(f'~/set_recording onto {bad}', lambda: c.call(
                SetBool, 'set_recording', SetBool.Request(data=True)).message[:100])
        probe.set_parameters({'record_dir': str(work / 'bags')})

        mnt = work / 'tmpfs'
        mnt.mkdir()
        res = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=4m', 'tmpfs', str(mnt)],
                             capture_output=True, text=True) if shutil.which('mount') else None
        if res is None or res.returncode != 0:
            print('  filling disk: skipped (cannot mount a tmpfs here)', flush=True)
            mnt = None
        else:
            def fill():
                r = probe.set_parameters({'record_dir': str(mnt), 'record': True})
                if not all(x.successful for x in r):
                    return 'could not start: ' + r[0].reason
                err = c.wait_value('recording_error', bool)
                probe.set_parameters({'record': False, 'record_dir': str(work / 'bags')})
                return (err or 'no recording error within 90 s')[:160]
            c.fault('recording onto a filling 4 MiB disk', fill)

        probe.set_parameters({'auto_reset': True})
        for k in range(3):
            def auto(k=k):
                c.call(Trigger, inject)
                n = c.wait_value('auto_resets', lambda v, k=k: v == str(k + 1))
                return f'auto_resets={n}'
            c.fault(f'SimulationError #{k + 1} with auto_reset', auto)
        probe.set_parameters({'auto_reset': False})

        def manual():
            t0 = time.monotonic()
            c.call(Trigger, inject)
            err = c.wait_value('error', bool, timeout=30.0)
            step = c.call(Trigger, 'step')
            reset = c.call(Trigger, 'reset')
            c.halts.append((t0, time.monotonic()))
            return f'error={bool(err)} step_refused={not step.success} reset={reset.message}'
        c.fault('SimulationError with ~/reset', manual)

        pub = probe.publisher('/cmd_vel', Twist)
        wheels = probe.publisher('/wheel_velocity_controller/commands', Float64MultiArray)
        for label, vx, wz in (('cmd_vel 1e308', 1e308, -1e308), ('cmd_vel NaN', float('nan'), 0.0)):
            def flood(vx=vx, wz=wz):
                m = Twist()
                m.linear.x, m.angular.z = vx, wz
                for _ in range(200):
                    pub.publish(m)
                time.sleep(1.5)
                _, v = c.status()
                return f'clamped={v.get("commands_clamped")} rejected={v.get("commands_rejected")}'
            c.fault(label, flood)

        def wrong_length():
            for _ in range(100):
                wheels.publish(Float64MultiArray(data=[1.0] * 7))
            time.sleep(1.5)
            return f'rejected={c.status()[1].get("commands_rejected")}'
        c.fault('wheel commands of the wrong length', wrong_length)
        c.fault('initial_pose 1e15 m', lambda: 'rejected' if not probe.set_parameters(
            {'initial_pose': [1e15, 0.0, 0.0]})[0].successful else 'ACCEPTED')
        c.fault('~/reset after it all', lambda: c.call(Trigger, 'reset').message)

        # still simulating?
        t_clock = [probe.last('/clock')]
        time.sleep(3.0)
        last = probe.last('/clock')
        t0 = t_clock[0].clock.sec + 1e-9 * t_clock[0].clock.nanosec
        t1 = last.clock.sec + 1e-9 * last.clock.nanosec
        alive = proc.alive() and t1 > t0 + 0.5
        arrivals = [t for t, _ in probe.timed('/clock')]
        gaps = 0
        for a, b in zip(arrivals, arrivals[1:]):
            if b - a > 1.0:
                during = ([lab for t, lab in c.starts if t <= a] or ['start-up'])[-1]
                halted = any(h0 <= a and b <= h1 + 0.5 for h0, h1 in c.halts)
                gaps += not halted
                print(f'  /clock gap of {b - a:.2f} s during: {during}'
                      + (' (error state until ~/reset: by design, not counted)' if halted
                         else ''), flush=True)
    except Exception as exc:  # noqa: BLE001 - reported in the last line
        print(f'campaign aborted: {type(exc).__name__}: {exc}', flush=True)
    finally:
        probe.close()
        code = proc.stop()
        if mnt is not None:
            subprocess.run(['umount', '-l', str(mnt)], capture_output=True)
        if code != 0:
            print(f'node exit code {code}; log: {log}', flush=True)
            print(proc.output()[-2000:], flush=True)
        if 'Traceback' in proc.output():
            print(f'node log holds a traceback: {log}', flush=True)
    tried = c.tried if c is not None else 0
    print(f'faults tried={tried} node_alive={"yes" if alive else "no"} clock_gaps_over_1s={gaps}')
    return 0 if alive and tried > 0 else 1


if __name__ == '__main__':
    sys.exit(main())
