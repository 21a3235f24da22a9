"""The ``delay_relay`` node: republish chosen topics after a latency, with jitter and drops.

For tests and demos of delayed teleoperation: one relay for the uplink
(operator commands -> rover), one for the downlink (telemetry -> operator).

Parameters:

- ``topics`` (string array): ``'<in> <out> <type>'`` per topic (or
  ``'<in>:<out>:<type>'``, quoted in YAML), ``<type>`` as ``pkg/msg/Type``
  (e.g. ``'/operator/cmd_vel /rover/cmd_vel geometry_msgs/msg/Twist'``);
- ``latency`` (s, >= 0, default 1.28): delay of every message on the node's
  clock (``use_sim_time`` follows /clock);
- ``jitter`` (s, >= 0, default 0): standard deviation of a normal delay
  added per message (the total delay is never below 0);
- ``drop`` (0..1, default 0): probability that a message is lost;
- ``keep_order`` (bool, default true): a message is never released before
  one that arrived earlier on the same topic (a link that keeps order);
- ``seed`` (int, default 0) of the jitter and drops;
- ``qos_depth`` (int, default 50), ``best_effort`` (bool, default false).

Messages pass through unchanged (their stamps are the sender's).  A
diagnostic ``delay_relay: <name>`` on ``diagnostics`` counts relayed and
dropped messages once a second.
"""
from __future__ import annotations

import heapq
import importlib
import itertools
import sys
import threading

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue


def message_class(type_name: str):
    """The message class of ``'pkg/msg/Type'`` (or ``'pkg/Type'``); ValueError if unknown."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        raise ValueError(f"message type must be 'pkg/msg/Type', got {type_name!r}")
    try:
        return getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError):
        raise ValueError(f'unknown message type {type_name!r} (package not installed?)') from None


def parse_spec(spec: str) -> tuple:
    """``'<in> <out> <type>'`` (or ``'<in>:<out>:<type>'``) -> (in, out, class);
    ValueError naming the spec."""
    parts = spec.split() if len(spec.split()) > 1 else spec.split(':')
    if len(parts) != 3 or not parts[0] or not parts[1]:
        raise ValueError(f"topics entry must be '<in> <out> <pkg/msg/Type>', got {spec!r}")
    return parts[0], parts[1], message_class(parts[2])


class DelayRelay(Node):
    def __init__(self, **kwargs):
        super().__init__('delay_relay', **kwargs)
        d = self.declare_parameter
        d('topics', [''])
        d('latency', 1.28)
        d('jitter', 0.0)
        d('drop', 0.0)
        d('keep_order', True)
        d('seed', 0)
        d('qos_depth', 50)
        d('best_effort', False)
        p = lambda n: self.get_parameter(n).value  # noqa: E731
        self.latency = max(0.0, float(p('latency')))
        self.jitter = max(0.0, float(p('jitter')))
        self.drop = min(1.0, max(0.0, float(p('drop'))))
        self.keep_order = bool(p('keep_order'))
        self.rng = np.random.default_rng(int(p('seed')))
        qos = QoSProfile(depth=int(p('qos_depth')))
        if p('best_effort'):
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        self._lock = threading.Lock()
        self._heap = []
        self._seq = itertools.count()
        self._last_due = {}
        self.relayed = self.dropped = 0
        self._pubs = {}
        for spec in [s for s in (p('topics') or []) if s]:
            try:
                src, dst, cls = parse_spec(spec)
            except ValueError as exc:
                self.get_logger().error(f'delay_relay: {exc}; entry skipped')
                continue
            pub = self.create_publisher(cls, dst, qos)
            self._pubs[src] = pub
            self.create_subscription(cls, src, lambda m, s=src: self._on_message(s, m), qos)
            self.get_logger().info(f'delay_relay: {src} -> {dst} ({cls.__name__}) after '
                                   f'{self.latency:g} s (jitter {self.jitter:g} s, drop {self.drop:g})')
        if not self._pubs:
            self.get_logger().warning("delay_relay: no topics to relay (set 'topics')")
        self.create_timer(0.005, self._release)
        self._diag = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_timer(1.0, self._diagnostics)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_message(self, src, msg):
        with self._lock:
            if self.drop > 0.0 and self.rng.random() < self.drop:
                self.dropped += 1
                return
            delay = self.latency + (self.rng.normal(0.0, self.jitter) if self.jitter > 0 else 0.0)
            due = self._now() + max(0.0, delay)
            if self.keep_order:
                due = max(due, self._last_due.get(src, -np.inf))
                self._last_due[src] = due
            heapq.heappush(self._heap, (due, next(self._seq), src, msg))

    def _release(self):
        now = self._now()
        out = []
        with self._lock:
            while self._heap and self._heap[0][0] <= now:
                _, _, src, msg = heapq.heappop(self._heap)
                out.append((src, msg))
            self.relayed += len(out)
        for src, msg in out:
            self._pubs[src].publish(msg)

    def _diagnostics(self):
        st = DiagnosticStatus(level=DiagnosticStatus.OK, name=f'delay_relay: {self.get_name()}',
                              message='relaying')
        with self._lock:
            pending = len(self._heap)
        st.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ('latency', self.latency), ('jitter', self.jitter), ('drop', self.drop),
            ('relayed', self.relayed), ('dropped', self.dropped), ('pending', pending))]
        self._diag.publish(DiagnosticArray(status=[st]))


def main(args=None):
    rclpy.init(args=args)
    node = DelayRelay()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
