"""Run the simulator node in a child process and talk to it: used by the tests, bench/node.py.

- :class:`NodeProcess` starts ``python -m terrasim_ros.node`` (or any
  executable) with parameters, reads its CPU time and RSS from /proc and stops
  it with a signal;
- :class:`Probe` is a client rclpy node in **its own Context**, spun in a
  background thread: it subscribes (keeping what arrives), publishes, calls
  services and sets parameters of the simulator, with timeouts.

The child inherits the environment given (default ``os.environ``); callers
must have set local-only DDS (the Makefile and test/conftest.py do).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Optional

CLK_TCK = os.sysconf('SC_CLK_TCK')


def format_parameter(value: Any) -> str:
    """A parameter value as ``--ros-args -p name:=<value>`` wants it (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(format_parameter(v) for v in value) + ']'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return value if value else "''"
    return str(value)


class NodeProcess:
    """The simulator node in a child process.

    ``parameters``: {name: value}; ``command``: the executable and its first
    arguments (default ``[sys.executable, '-m', 'terrasim_ros.node']``);
    ``log``: file receiving the child's stdout and stderr; ``namespace``: the
    node's namespace (``-r __ns:=...``).
    """

    def __init__(self, parameters: Optional[dict] = None, *, command=None, env=None,
                 log: Optional[Path] = None, node_name: str = 'terrasim',
                 namespace: Optional[str] = None):
        self.command = list(command or [sys.executable, '-m', 'terrasim_ros.node'])
        self.parameters = dict(parameters or {})
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault('PYTHONUNBUFFERED', '1')
        self.log = Path(log) if log is not None else None
        self.node_name = node_name
        self.namespace = namespace
        self.proc: Optional[subprocess.Popen] = None

    def start(self) -> 'NodeProcess':
        args = list(self.command) + ['--ros-args']
        if self.namespace:
            args += ['-r', f'__ns:={self.namespace}']
        for name, value in self.parameters.items():
            args += ['-p', f'{name}:={format_parameter(value)}']
        out = open(self.log, 'wb') if self.log is not None else subprocess.DEVNULL
        try:
            self.proc = subprocess.Popen(args, env=self.env, stdout=out,
                                         stderr=subprocess.STDOUT)
        finally:
            if out is not subprocess.DEVNULL:
                out.close()
        return self

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def cpu_seconds(self) -> float:
        """User + system CPU time of the process so far (s), from /proc/<pid>/stat."""
        with open(f'/proc/{self.pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK

    def rss_bytes(self) -> int:
        """Resident set size (bytes), from /proc/<pid>/status."""
        with open(f'/proc/{self.pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) * 1024
        raise RuntimeError(f'no VmRSS for pid {self.pid}')

    def output(self) -> str:
        return self.log.read_text(errors='replace') if self.log is not None and \
            self.log.exists() else ''

    def stop(self, sig=signal.SIGINT, timeout: float = 60.0) -> int:
        """Send ``sig`` and wait; SIGKILL after ``timeout`` (s; generous: a loaded machine
        can take many seconds to close a bag).  Returns the exit code."""
        if self.proc is None:
            return 0
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        return self.proc.returncode

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


#: Default deadline (s) of the Probe's waits and calls.  Generous on purpose:
#: on a loaded machine DDS discovery of a new endpoint takes up to ~10 s and a
#: service may wait for the physics thread; a deadline only bounds a failure.
TIMEOUT = 60.0


class Probe:
    """A client node in its own rclpy Context, spun in a background thread."""

    def __init__(self, name: str = 'terrasim_probe', *, target: str = '/terrasim'):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        self.target = target.rstrip('/')
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Lock()
        self.received: dict[str, list] = {}
        self._clients = {}
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        from rclpy.executors import ExternalShutdownException
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except (ExternalShutdownException, Exception):  # noqa: BLE001 - shutting down
            pass

    # -- topics ---------------------------------------------------------
    def subscribe(self, topic: str, msg_type, qos=None, *, keep: int = 100000):
        """Keep ``(monotonic time, message)`` of every message on ``topic`` (the newest ``keep``)."""
        from rclpy.qos import QoSProfile
        self.received.setdefault(topic, [])

        def cb(msg, topic=topic):
            with self._lock:
                box = self.received[topic]
                box.append((time.monotonic(), msg))
                if len(box) > keep:
                    del box[:len(box) - keep]
        self.node.create_subscription(msg_type, topic, cb, qos or QoSProfile(depth=100))

    def messages(self, topic: str) -> list:
        with self._lock:
            return [m for _, m in self.received.get(topic, [])]

    def timed(self, topic: str) -> list:
        with self._lock:
            return list(self.received.get(topic, []))

    def last(self, topic: str):
        with self._lock:
            box = self.received.get(topic, [])
            return box[-1][1] if box else None

    def clear(self, topic: Optional[str] = None):
        with self._lock:
            for k in ([topic] if topic else list(self.received)):
                self.received[k] = []

    def wait_for(self, predicate: Callable[[], bool], timeout: float = TIMEOUT,
                 what: str = 'condition') -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise TimeoutError(f'{what} not met within {timeout} s')
            time.sleep(0.01)

    def wait_messages(self, topic: str, n: int = 1, timeout: float = TIMEOUT) -> list:
        self.wait_for(lambda: len(self.received.get(topic, [])) >= n, timeout,
                      f'{n} message(s) on {topic}')
        return self.messages(topic)

    def publisher(self, topic: str, msg_type, qos=None):
        from rclpy.qos import QoSProfile
        return self.node.create_publisher(msg_type, topic, qos or QoSProfile(depth=10))

    # -- services -------------------------------------------------------
    def service(self, name: str) -> str:
        return name if name.startswith('/') else f'{self.target}/{name}'

    def call(self, srv_type, name: str, request=None, timeout: float = TIMEOUT):
        """Call a service (``name`` relative to the simulator node, e.g. ``'reset'``)."""
        full = self.service(name)
        client = self._clients.get(full)
        if client is None:
            client = self._clients[full] = self.node.create_client(srv_type, full)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {full} not available within {timeout} s')
        future = client.call_async(request if request is not None else srv_type.Request())
        self.wait_for(future.done, timeout, f'response of {full}')
        return future.result()

    def set_parameters(self, values: dict, timeout: float = TIMEOUT) -> list:
        """Set parameters of the simulator; return the SetParametersResult list."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        req = SetParameters.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        return list(self.call(SetParameters, 'set_parameters', req, timeout).results)

    def get_parameters(self, names: list, timeout: float = TIMEOUT) -> dict:
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        req = GetParameters.Request(names=list(names))
        res = self.call(GetParameters, 'get_parameters', req, timeout)
        return {n: parameter_value_to_python(v) for n, v in zip(names, res.values)}

    def close(self):
        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception:  # noqa: BLE001
            pass
        self.node.destroy_node()
        self.context.try_shutdown()
        self._thread.join(timeout=2.0)


def wait_ready(probe: Probe, proc: NodeProcess, timeout: float = 300.0) -> None:
    """Wait until the simulator publishes /clock; fail fast if it died.

    ``timeout`` (s) is generous: a node's start-up (imports, numba cache, DDS
    discovery) has taken over 60 s on a loaded 2-core machine."""
    from rosgraph_msgs.msg import Clock
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    if '/clock' not in probe.received:
        probe.subscribe('/clock', Clock, QoSProfile(depth=10,
                                                    reliability=ReliabilityPolicy.BEST_EFFORT))
    deadline = time.monotonic() + timeout
    while not probe.received.get('/clock'):
        if not proc.alive():
            raise RuntimeError(f'simulator exited with code {proc.proc.returncode}:\n'
                               f'{proc.output()[-3000:]}')
        if time.monotonic() > deadline:
            raise TimeoutError(f'no /clock within {timeout} s:\n{proc.output()[-3000:]}')
        time.sleep(0.05)
