"""Subscriptions whose messages the simulator node's physics thread takes itself (no executor).

Each command message the executor handled cost the node about 3.5 ms of CPU
(issue 10): the ``MultiThreadedExecutor`` rebuilds its wait set over every
entity of the node (some 60: services, timers, the QoS event handlers of
~27 publishers) in Python on each wake-up, and woke up about three times per
message (the main thread's voluntary context switches: the message, the
worker's completion, the next wait): 3.5 % of a core at 10 Hz of ``cmd_vel``.

The node applies the newest command at the start of each publish period
anyway, so its physics thread takes the command messages there itself
(:meth:`PolledSubscriptions.poll`, a non-blocking ``take`` on each
subscription until it is empty) and the executor never sees them:

- :class:`PolledCallbackGroup` is a callback group the executor may not run
  subscriptions of (``can_execute`` is False for them, so they are not even
  put in its wait set);
- the subscriptions have no QoS event handlers: with Fast DDS an event
  handler in the executor's wait set wakes it on every message that arrives
  on its subscription (they share the reader's status condition) until the
  message is taken, a busy loop of ~3 ms wake-ups.  rclpy's default handler
  only logged an incompatible-QoS warning; the node's 1 Hz graph check
  (:func:`~terrasim_ros.node_commands.qos_mismatch_warnings`) says it instead;
- the subscriptions are ordinary rclpy subscriptions of the node (same names,
  types and QoS, listed by ``ros2 node info``), destroyed with it.

Messages are handed to their callbacks in the order they were received
(across topics too: by their ``received_timestamp``), as the executor would
have run them.
"""
from __future__ import annotations

from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidHandle
from rclpy.subscription import Subscription

__all__ = ['PolledCallbackGroup', 'PolledSubscriptions']

#: At most this many messages per subscription and poll (a flood cannot hold the
#: physics thread; the QoS history depth bounds what is queued anyway).
MAX_PER_POLL = 100


class PolledCallbackGroup(CallbackGroup):
    """A callback group whose subscriptions the executor never runs (their owner takes them)."""

    def can_execute(self, entity) -> bool:
        return not isinstance(entity, Subscription)

    def beginning_execution(self, entity) -> bool:
        return not isinstance(entity, Subscription)

    def ending_execution(self, entity) -> None:
        pass


class PolledSubscriptions:
    """The node's polled subscriptions: ``add`` them, then ``poll`` from the thread that owns them."""

    def __init__(self):
        self.group = PolledCallbackGroup()
        self._subs = []            # (Subscription, callback(msg))

    def add(self, node, msg_type, topic: str, callback, qos):
        """``node.create_subscription`` in :attr:`group`; ``callback(msg)`` runs in :meth:`poll`."""
        sub = node.create_subscription(
            msg_type, topic, callback, qos, callback_group=self.group,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self._subs.append((sub, callback))
        return sub

    def poll(self) -> int:
        """Take every waiting message (at most :data:`MAX_PER_POLL` per subscription) and
        hand each to its callback in the order received; returns how many were taken."""
        got = []
        for k, (sub, _) in enumerate(self._subs):
            handle = sub.handle
            for _ in range(MAX_PER_POLL):
                try:
                    with handle:
                        taken = handle.take_message(sub.msg_type, sub.raw)
                except InvalidHandle:          # destroyed (shutdown)
                    break
                if taken is None:
                    break
                got.append((taken[1].get('received_timestamp') or 0, k, len(got), taken[0]))
        if len(got) > 1:
            got.sort(key=lambda g: g[:3])
        subs = self._subs
        for _, k, _, msg in got:
            subs[k][1](msg)
        return len(got)
