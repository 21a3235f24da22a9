"""TF of the rover's links: what robot_state_publisher would publish, from the simulator's own kinematics.

:func:`terrasim_ros.core.link_frames.link_tree` gives every URDF joint as a
``parent link -> child link`` edge; this module turns the edges into
geometry_msgs/TransformStamped:

- :func:`link_transforms`: the movable joints at a Snapshot's joint positions
  (sent on ``/tf`` with ``odom -> base_link`` and the contact frames, see
  :func:`terrasim_ros.ros_messages.snapshot_messages`);
- :func:`static_transforms` / :func:`static_tf_message`: the fixed joints,
  for ``/tf_static`` (published once, latched).

The URDF's root link is renamed ``base_frame`` (the node's ``base_frame``
parameter, ``base_link`` by default) so that the link tree hangs under the
odometry's child frame.  Needs geometry_msgs; tf2_msgs only for
:func:`static_tf_message`.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion, Transform, TransformStamped, Vector3
from std_msgs.msg import Header

from terrasim_ros.core.link_frames import LinkTree, movable_transforms
from terrasim_ros.core.spatial import matrix_to_quat

__all__ = ['link_transforms', 'static_transforms', 'static_tf_message']


def _stamp(time_s: float) -> Time:
    sec, nanosec = divmod(int(round(float(time_s) * 1e9)), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def _message(stamp: Time, parent: str, child: str, rot, xyz) -> TransformStamped:
    q = matrix_to_quat(np.asarray(rot, float))
    return TransformStamped(
        header=Header(stamp=stamp, frame_id=parent), child_frame_id=child,
        transform=Transform(
            translation=Vector3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            rotation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))))


def _name(tree: LinkTree, link: str, base_frame: str) -> str:
    return base_frame if link == tree.root else link


def link_transforms(tree: LinkTree, snapshot, *, base_frame: str = 'base_link',
                    joint_positions: Sequence[float] | None = None) -> list[TransformStamped]:
    """One TransformStamped per movable URDF joint, parent link -> child link, at the snapshot's time.

    ``joint_positions`` (nm,) default: ``snapshot.joint_positions`` (the
    Snapshot's joints are the model's full coordinates, ``tree.joints``).
    Raises ValueError on a wrong length or non-finite position.
    """
    q = snapshot.joint_positions if joint_positions is None else joint_positions
    rot, xyz = movable_transforms(tree, q)
    stamp = _stamp(snapshot.time)
    return [_message(stamp, _name(tree, parent, base_frame), child, rot[k], xyz[k])
            for k, (parent, child) in enumerate(zip(tree.parents, tree.children))]


def static_transforms(tree: LinkTree, *, time_s: float = 0.0,
                      base_frame: str = 'base_link') -> list[TransformStamped]:
    """One TransformStamped per fixed URDF joint (for /tf_static), stamped ``time_s``."""
    stamp = _stamp(time_s)
    return [_message(stamp, _name(tree, e.parent, base_frame), e.child, e.rotation,
                     e.translation) for e in tree.static]


def static_tf_message(tree: LinkTree, *, time_s: float = 0.0, base_frame: str = 'base_link'):
    """tf2_msgs/TFMessage of :func:`static_transforms` (raises ImportError without tf2_msgs)."""
    from tf2_msgs.msg import TFMessage
    return TFMessage(transforms=static_transforms(tree, time_s=time_s, base_frame=base_frame))
