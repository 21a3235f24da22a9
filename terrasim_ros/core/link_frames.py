"""The rover's URDF link tree as transforms parent link -> child link, from the model's kinematics.

What robot_state_publisher computes from a URDF and joint states, done here
from the :class:`~terrasim_ros.core.rover.RoverModel` the engine simulates, so
the simulator can publish every link on /tf without robot_state_publisher:

- one edge per URDF joint, ``parent link -> child link`` with the URDF's own
  link names (fixed links merged into a body by the model keep their frames);
- fixed joints are constant (:attr:`LinkTree.static`, for /tf_static);
- a movable joint's edge is its origin followed by the joint motion:
  a rotation of ``q`` rad about the axis (revolute, continuous) or a
  translation of ``q`` m along it (prismatic), axis in the child frame.

The numbers come from the model (joint origins folded into body frames by the
rover loader, and its ``frames`` table of merged links); only the names of each
joint's parent link are read from the URDF text.  No ROS imports.

Rotations are (3, 3) matrices (columns: child axes in the parent frame),
translations (3,) in metres in the parent frame.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

__all__ = ['LinkTree', 'StaticEdge', 'link_tree', 'movable_transforms', 'axis_rotations']


@dataclass(frozen=True)
class StaticEdge:
    """A fixed URDF joint: pose of ``child`` in ``parent`` (rotation (3, 3), translation (3,) m)."""

    joint: str
    parent: str
    child: str
    rotation: np.ndarray
    translation: np.ndarray


@dataclass(frozen=True)
class LinkTree:
    """Every URDF joint of a rover as a parent -> child edge.

    Movable edges (``nm = len(joints)``, in the model's full-coordinate order,
    so ``joint_positions`` of a Snapshot applies element by element):
    ``joints``, ``parents``, ``children`` (names), ``origin_rotation`` (nm, 3, 3)
    and ``origin_translation`` (nm, 3): the joint frame in the parent link,
    ``axis`` (nm, 3) unit axis in the joint (= child) frame, ``prismatic``
    (nm,) bool.  ``static``: the fixed joints.  All arrays read-only.
    """

    joints: tuple
    parents: tuple
    children: tuple
    origin_rotation: np.ndarray
    origin_translation: np.ndarray
    axis: np.ndarray
    prismatic: np.ndarray
    static: tuple

    @property
    def links(self) -> tuple:
        """Every link name reached by an edge, plus the root (first)."""
        names = [self.root]
        for name in self.children + tuple(e.child for e in self.static):
            if name not in names:
                names.append(name)
        return tuple(names)

    @property
    def root(self) -> str:
        """The root link (``base_link``)."""
        children = set(self.children) | {e.child for e in self.static}
        for name in self.parents + tuple(e.parent for e in self.static):
            if name not in children:
                return name
        return 'base_link'


def _ro(a, dtype=float) -> np.ndarray:
    a = np.array(a, dtype=dtype)
    a.setflags(write=False)
    return a


def _joint_parents(urdf_xml: str) -> dict:
    """URDF joint name -> (type, parent link, child link)."""
    root = ET.fromstring(urdf_xml)
    out = {}
    for node in root.findall('joint'):
        out[node.get('name')] = (node.get('type'), node.find('parent').get('link'),
                                 node.find('child').get('link'))
    return out


def link_tree(model) -> LinkTree:
    """The :class:`LinkTree` of a RoverModel (``model.urdf_xml`` gives the joints' parent links).

    Raises ValueError if the URDF and the model disagree (a joint missing from
    either), which a model from :func:`~terrasim_ros.core.rover.load_rover`
    never does.
    """
    joints = _joint_parents(model.urdf_xml)
    frames = model.frames
    link_names = tuple(model.link_names)

    def pose_in_body(link):
        body, rot, xyz = frames[link]
        return int(body), np.asarray(rot, float), np.asarray(xyz, float)

    names, parents, children, rots, xyzs, axes, prismatic = [], [], [], [], [], [], []
    for k, joint in enumerate(model.joint_names):
        body = k + 1                       # body i is moved by full coordinate i - 1
        if joint not in joints:
            raise ValueError(f'joint {joint!r} of the model is not in its URDF')
        jtype, parent, child = joints[joint]
        if link_names[body] != child:
            raise ValueError(f'joint {joint!r}: model body {link_names[body]!r} is not the '
                             f'URDF child {child!r}')
        b, rp, pp = pose_in_body(parent)
        if b != int(model.parent[body]):
            raise ValueError(f'joint {joint!r}: parent link {parent!r} is not on the parent body')
        # Joint frame in the parent body: the model's folded origin.  In the parent link:
        r_o = np.asarray(model.origin_rotation[body], float)
        p_o = np.asarray(model.origin_translation[body], float)
        names.append(joint)
        parents.append(parent)
        children.append(child)
        rots.append(rp.T @ r_o)
        xyzs.append(rp.T @ (p_o - pp))
        axes.append(np.asarray(model.axis[body], float))
        prismatic.append(int(model.joint_type[body]) == 2)
    static = []
    for joint, (jtype, parent, child) in joints.items():
        if jtype != 'fixed':
            continue
        bp, rp, pp = pose_in_body(parent)
        bc, rc, pc = pose_in_body(child)
        if bp != bc:
            raise ValueError(f'fixed joint {joint!r}: {parent!r} and {child!r} are on '
                             'different bodies')
        static.append(StaticEdge(joint, parent, child, _ro(rp.T @ rc), _ro(rp.T @ (pc - pp))))
    nm = len(names)
    return LinkTree(
        joints=tuple(names), parents=tuple(parents), children=tuple(children),
        origin_rotation=_ro(np.reshape(rots, (nm, 3, 3))),
        origin_translation=_ro(np.reshape(xyzs, (nm, 3))),
        axis=_ro(np.reshape(axes, (nm, 3))), prismatic=_ro(prismatic, bool),
        static=tuple(static))


def axis_rotations(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of ``angle`` (n,) rad about unit ``axis`` (n, 3) (Rodrigues)."""
    a = np.asarray(axis, float)
    t = np.asarray(angle, float)
    c, s = np.cos(t)[:, None, None], np.sin(t)[:, None, None]
    k = np.zeros((len(t), 3, 3))
    k[:, 0, 1], k[:, 0, 2] = -a[:, 2], a[:, 1]
    k[:, 1, 0], k[:, 1, 2] = a[:, 2], -a[:, 0]
    k[:, 2, 0], k[:, 2, 1] = -a[:, 1], a[:, 0]
    outer = a[:, :, None] * a[:, None, :]
    return c * np.eye(3) + s * k + (1.0 - c) * outer


def movable_transforms(tree: LinkTree, joint_positions) -> tuple[np.ndarray, np.ndarray]:
    """Poses of the movable joints' child links in their parent links.

    ``joint_positions`` (nm,) rad or m, in ``tree.joints`` order (a
    Snapshot's ``joint_positions``).  Returns ``(rotation (nm, 3, 3),
    translation (nm, 3))``.  Raises ValueError on a wrong length or a
    non-finite value.
    """
    q = np.asarray(joint_positions, dtype=float).ravel()
    nm = len(tree.joints)
    if q.shape != (nm,):
        raise ValueError(f'joint_positions has {q.size} values, expected {nm} '
                         f'({", ".join(tree.joints)})')
    if not np.all(np.isfinite(q)):
        raise ValueError(f'joint_positions are not all finite: {q.tolist()}')
    rot = tree.origin_rotation.copy()
    xyz = tree.origin_translation.copy()
    if nm == 0:
        return rot, xyz
    rev = ~tree.prismatic
    if np.any(rev):
        rot[rev] = tree.origin_rotation[rev] @ axis_rotations(tree.axis[rev], q[rev])
    if np.any(tree.prismatic):
        pri = tree.prismatic
        xyz[pri] = xyz[pri] + np.einsum('nij,nj->ni', tree.origin_rotation[pri],
                                        tree.axis[pri] * q[pri, None])
    return rot, xyz
