"""Rover description: a URDF (tree, masses, inertias, joints) plus a YAML file.

``load_rover(name_or_path) -> RoverModel`` reads ``config/rovers/<name>.yaml``
(or any YAML path).  The YAML names its URDF (relative to the YAML file) and
adds what URDF cannot say: which links are wheels and their terramechanics
geometry, motor limits and controller gains, steering joints, the drive type
and linear joint couplings (the differential ``q_right = -q_left``).

Model conventions (see docs/dynamics.md):

* Bodies: fixed URDF joints are merged into their parent (mass, centre of mass
  and inertia combined exactly), so every body except the base (index 0,
  ``base_link``) hangs from exactly one movable joint.  Body ``i >= 1`` is
  moved by full coordinate ``i - 1``: ``joint_names[i - 1]``.  Bodies are in
  topological order (a parent comes before its children).
* Joint kinematics as URDF: the child frame is ``parent * origin * motion(q)``
  with the motion a rotation about (revolute, continuous) or a translation
  along (prismatic) ``axis`` given in the child (joint) frame.
* Couplings are exact: ``q_full = G @ q`` with ``G`` (nq_full, nq) constant;
  ``q`` holds the independent (reduced) coordinates ``coordinate_names``.
* Wheel frame: origin at the wheel centre (the wheel link origin, on the spin
  axis); it does not spin.  Column y is the spin axis, column z is the wheel
  mount's z axis made orthogonal to it, column x = y x z is the heading a
  positive spin rate rolls the wheel toward.  For the shipped rovers (axis
  +y, REP 103) at the nominal pose: x forward, y left, z up.

Nothing half-built is returned: any problem raises ``RoverFileError`` (a
``ValueError``) naming the file and the element.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from terrasim_ros.core.yamlio import load_yaml, one_line

from terrasim_ros.paths import resolve_named

__all__ = [
    'RoverFileError', 'WheelSpec', 'SteeringSpec', 'RoverModel', 'load_rover',
    'JOINT_REVOLUTE', 'JOINT_PRISMATIC', 'rpy_matrix',
]

JOINT_REVOLUTE = 1   # revolute and continuous
JOINT_PRISMATIC = 2

_MOVABLE = {'revolute': JOINT_REVOLUTE, 'continuous': JOINT_REVOLUTE,
            'prismatic': JOINT_PRISMATIC}
DRIVES = ('skid_steer', 'explicit_steering')


class RoverFileError(ValueError):
    """A rover YAML or URDF file is invalid; the message names file and element."""

    def __init__(self, file, element: str, problem: str):
        self.file = str(file)
        self.element = element
        super().__init__(f'{file}: {element}: {problem}')


@dataclass(frozen=True)
class WheelSpec:
    """One wheel.  Lengths in m, torque N m, speed rad/s.

    ``joint_index`` indexes the full coordinates (``RoverModel.joint_names``);
    ``link_index`` indexes ``RoverModel.link_names``.  ``kp`` (N m s/rad) and
    ``ki`` (N m/rad) are the gains of the wheel-speed PI controller.
    """
    name: str
    link: str
    link_index: int
    joint: str
    joint_index: int
    radius: float
    width: float
    lug_height: float
    lug_count: int
    shearing_radius: float
    deformation_radius: float
    max_torque: float
    max_speed: float
    kp: float
    ki: float


@dataclass(frozen=True)
class SteeringSpec:
    """One steering joint.  Angles rad, rate rad/s, torque N m.

    ``joint_index`` indexes the full coordinates.  ``kp`` (N m/rad), ``kd``
    (N m s/rad): PD position controller gains.  ``wheel`` is the name of the
    wheel it steers (the wheel whose link descends from this joint's child).
    """
    name: str
    joint: str
    joint_index: int
    lower: float
    upper: float
    max_rate: float
    kp: float
    kd: float
    max_torque: float
    wheel: str = ''


def _ro(a, dtype=float) -> np.ndarray:
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class RoverModel:
    """Immutable rover description.  All arrays are read-only.

    Per body (``nl = len(link_names)``; body 0 = base, body i >= 1 moved by
    full coordinate ``i - 1``):

    * ``parent`` (nl,) int, -1 for the base;
    * ``joint_type`` (nl,) int: 0 base, 1 revolute/continuous, 2 prismatic;
    * ``origin_rotation`` (nl, 3, 3), ``origin_translation`` (nl, 3): joint
      origin in the parent body frame (fixed joints folded in);
    * ``axis`` (nl, 3): unit joint axis in the body's own frame;
    * ``mass`` (nl,) kg, ``com`` (nl, 3) m in the body frame, ``inertia``
      (nl, 3, 3) kg m^2 about the centre of mass in the body frame.

    Coordinates: ``joint_names`` (nq_full) full, ``coordinate_names`` (nq)
    independent; ``coupling`` G (nq_full, nq); ``nv = 6 + nq``.
    Joint limits (full coordinates): ``joint_lower``, ``joint_upper`` (rad or
    m; +-inf when absent), ``joint_effort``, ``joint_velocity`` (inf absent).

    Wheels (``nw``): ``wheels`` specs plus arrays ``wheel_radius``,
    ``wheel_width``, ``wheel_lug_height``, ``wheel_lug_count``,
    ``wheel_shearing_radius``, ``wheel_deformation_radius`` (nw,),
    ``wheel_link_index``, ``wheel_joint_index`` (nw,) int,
    ``wheel_frame_offset`` (nw, 3, 3): constant rotation from the wheel
    joint frame at zero spin to the wheel frame,
    ``wheel_position_nominal`` (nw, 3): wheel centres in the base frame at
    q = 0, ``wheel_steering_index`` (nw,) int: index into ``steering`` of the
    joint steering that wheel, -1 when none.
    ``steering_position_nominal`` (ns, 3): steering joint origins in the base
    frame at q = 0 (on the steering axis).

    ``frames``: every URDF link name -> (body index, rotation (3, 3),
    translation (3,)) of that link frame in the body frame (identity for the
    bodies themselves; merged fixed links get their offset).
    """
    name: str
    source: Path
    urdf_path: Path
    urdf_xml: str
    link_names: tuple
    joint_names: tuple
    coordinate_names: tuple
    nq_full: int
    nq: int
    nv: int
    coupling: np.ndarray
    parent: np.ndarray
    joint_type: np.ndarray
    origin_rotation: np.ndarray
    origin_translation: np.ndarray
    axis: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    joint_effort: np.ndarray
    joint_velocity: np.ndarray
    wheels: tuple
    steering: tuple
    drive: str
    total_mass: float
    wheel_radius: np.ndarray
    wheel_width: np.ndarray
    wheel_lug_height: np.ndarray
    wheel_lug_count: np.ndarray
    wheel_shearing_radius: np.ndarray
    wheel_deformation_radius: np.ndarray
    wheel_link_index: np.ndarray
    wheel_joint_index: np.ndarray
    wheel_frame_offset: np.ndarray
    wheel_position_nominal: np.ndarray
    wheel_steering_index: np.ndarray
    steering_position_nominal: np.ndarray
    frames: dict = field(repr=False)
    coupled: bool = False
    #: Body-twist command limits ``{'linear': AxisLimits, 'angular': AxisLimits}``
    #: (``commands.AxisLimits``; the rover file's ``command_limits``); none = unlimited.
    command_limits: dict = field(default=None, repr=False)

    @property
    def nw(self) -> int:
        """Number of wheels."""
        return len(self.wheels)

    @property
    def nl(self) -> int:
        """Number of bodies (links after merging fixed joints)."""
        return len(self.link_names)

    @property
    def wheel_names(self) -> tuple:
        return tuple(w.name for w in self.wheels)

    @property
    def steering_names(self) -> tuple:
        return tuple(s.name for s in self.steering)

    def link_index(self, link: str) -> int:
        """Body index of a URDF link name (merged fixed links map to their body)."""
        try:
            return self.frames[link][0]
        except KeyError:
            raise KeyError(f'rover {self.name!r} has no link {link!r} '
                           f'(links: {", ".join(self.link_names)})') from None

    def joint_index(self, joint: str) -> int:
        """Full-coordinate index of a movable joint name."""
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise KeyError(f'rover {self.name!r} has no movable joint {joint!r}') from None

    def full_positions(self, q: np.ndarray) -> np.ndarray:
        """Full joint positions (nq_full,) from reduced ``q`` (nq,): ``G @ q``."""
        return self.coupling @ np.asarray(q, dtype=float)

    def reduce_forces(self, tau_full: np.ndarray) -> np.ndarray:
        """Reduced generalized joint forces (nq,) from full ones (nq_full,): ``G.T @ tau``.

        Motors act on individual joints; this is the virtual-work projection
        onto the independent coordinates.
        """
        return self.coupling.T @ np.asarray(tau_full, dtype=float)


# ---------------------------------------------------------------- helpers

def rpy_matrix(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw (rad) to rotation matrix: Rz(y) Ry(p) Rx(r)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _floats(file, element, text, n, default=None):
    if text is None:
        if default is None:
            raise RoverFileError(file, element, 'missing')
        return np.array(default, dtype=float)
    try:
        vals = [float(v) for v in text.split()]
    except ValueError:
        raise RoverFileError(file, element, f'not numbers: {text!r}') from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise RoverFileError(file, element, f'needs {n} finite numbers, got {text!r}')
    return np.array(vals)


def _origin(file, element, node):
    o = node.find('origin')
    if o is None:
        return np.eye(3), np.zeros(3)
    xyz = _floats(file, f'{element}/origin@xyz', o.get('xyz'), 3, (0, 0, 0))
    rpy = _floats(file, f'{element}/origin@rpy', o.get('rpy'), 3, (0, 0, 0))
    return rpy_matrix(rpy), xyz


def _parse_inertial(file, link_name, node):
    """Return (mass, com (3,), inertia about com in link frame (3, 3)) or None."""
    inertial = node.find('inertial')
    el = f'link {link_name!r} inertial'
    if inertial is None:
        return None
    rot, com = _origin(file, el, inertial)
    m_node = inertial.find('mass')
    if m_node is None or m_node.get('value') is None:
        raise RoverFileError(file, el, 'missing <mass value=...>')
    mass = float(_floats(file, f'{el}/mass', m_node.get('value'), 1)[0])
    if not mass > 0.0:
        raise RoverFileError(file, f'{el}/mass', f'mass must be positive, got {mass}')
    i_node = inertial.find('inertia')
    if i_node is None:
        raise RoverFileError(file, el, 'missing <inertia>')
    vals = {}
    for key in ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz'):
        text = i_node.get(key)
        if text is None:
            raise RoverFileError(file, f'{el}/inertia', f'missing attribute {key}')
        vals[key] = float(_floats(file, f'{el}/inertia@{key}', text, 1)[0])
    inertia = np.array([[vals['ixx'], vals['ixy'], vals['ixz']],
                        [vals['ixy'], vals['iyy'], vals['iyz']],
                        [vals['ixz'], vals['iyz'], vals['izz']]])
    _check_inertia(file, f'{el}/inertia', inertia)
    return mass, com, rot @ inertia @ rot.T


def _check_inertia(file, element, inertia):
    if not np.allclose(inertia, inertia.T, rtol=0, atol=1e-12 * max(1.0, np.abs(inertia).max())):
        raise RoverFileError(file, element, 'inertia tensor is not symmetric')
    eig = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if not eig[0] > 0.0:
        raise RoverFileError(file, element,
                             f'inertia tensor is not positive definite (principal moments {eig.tolist()})')
    tol = 1e-9 * eig.sum()
    a, b, c = eig
    if a + b < c - tol:
        raise RoverFileError(file, element,
                             f'principal moments {eig.tolist()} break the triangle inequality '
                             f'({a:g} + {b:g} < {c:g})')


def _combine(m1, c1, i1, m2, c2, i2):
    """Combine two rigid bodies (mass, com, inertia about com) in one frame."""
    m = m1 + m2
    c = (m1 * c1 + m2 * c2) / m
    def shift(mi, ci):
        d = ci - c
        return mi * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return m, c, i1 + shift(m1, c1) + i2 + shift(m2, c2)


# ---------------------------------------------------------------- URDF

def _parse_urdf(file: Path, text: str):
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RoverFileError(file, 'xml', f'not well-formed XML: {exc}') from None
    if root.tag != 'robot':
        raise RoverFileError(file, root.tag, 'the root element must be <robot>')
    links = {}
    for node in root.findall('link'):
        name = node.get('name')
        if not name:
            raise RoverFileError(file, 'link', 'a <link> has no name')
        if name in links:
            raise RoverFileError(file, f'link {name!r}', 'defined twice')
        links[name] = node
    joints = []
    child_of = {}
    names = set()
    for node in root.findall('joint'):
        name = node.get('name')
        if not name:
            raise RoverFileError(file, 'joint', 'a <joint> has no name')
        if name in names:
            raise RoverFileError(file, f'joint {name!r}', 'defined twice')
        names.add(name)
        el = f'joint {name!r}'
        jtype = node.get('type')
        if jtype not in _MOVABLE and jtype != 'fixed':
            raise RoverFileError(file, el, f'unsupported joint type {jtype!r} '
                                 '(use revolute, continuous, prismatic or fixed)')
        p = node.find('parent')
        c = node.find('child')
        if p is None or c is None or not p.get('link') or not c.get('link'):
            raise RoverFileError(file, el, 'needs <parent link=...> and <child link=...>')
        parent, child = p.get('link'), c.get('link')
        for role, ln in (('parent', parent), ('child', child)):
            if ln not in links:
                raise RoverFileError(file, f'{el}/{role}', f'unknown link {ln!r}')
        if child in child_of:
            raise RoverFileError(file, el, f'link {child!r} already has parent joint '
                                 f'{child_of[child]["name"]!r}: the links form a loop, not a tree')
        rot, xyz = _origin(file, el, node)
        axis = np.array([1.0, 0.0, 0.0])
        if jtype in _MOVABLE:
            a = node.find('axis')
            axis = _floats(file, f'{el}/axis@xyz', a.get('xyz') if a is not None else None, 3,
                           (1, 0, 0))
            n = float(np.linalg.norm(axis))
            if not n > 1e-9:
                raise RoverFileError(file, f'{el}/axis', 'axis must be a non-zero vector')
            axis = axis / n
        lower, upper, effort, velocity = -np.inf, np.inf, np.inf, np.inf
        lim = node.find('limit')
        if lim is not None:
            def num(key, default):
                t = lim.get(key)
                return default if t is None else float(_floats(file, f'{el}/limit@{key}', t, 1)[0])
            effort, velocity = num('effort', np.inf), num('velocity', np.inf)
            if jtype in ('revolute', 'prismatic'):
                lower, upper = num('lower', 0.0), num('upper', 0.0)
                if lower > upper:
                    raise RoverFileError(file, f'{el}/limit', f'lower {lower} > upper {upper}')
        elif jtype in ('revolute', 'prismatic'):
            raise RoverFileError(file, el, f'a {jtype} joint needs a <limit>')
        rec = dict(name=name, type=jtype, parent=parent, child=child, rot=rot, xyz=xyz,
                   axis=axis, lower=lower, upper=upper, effort=effort, velocity=velocity)
        child_of[child] = rec
        joints.append(rec)
    roots = [n for n in links if n not in child_of]
    if not roots:
        raise RoverFileError(file, 'joints', 'every link has a parent: the links form a loop')
    if len(roots) > 1:
        raise RoverFileError(file, f'link {roots[1]!r}',
                             f'a second root (links without a parent joint: {", ".join(roots)}); '
                             'a rover must be one tree')
    if roots[0] != 'base_link':
        raise RoverFileError(file, f'link {roots[0]!r}', 'the root link must be named base_link')
    # reachability (a cycle not containing the root would be unreachable)
    children = {n: [] for n in links}
    for j in joints:
        children[j['parent']].append(j)
    seen = {'base_link'}
    stack = ['base_link']
    while stack:
        for j in children[stack.pop()]:
            seen.add(j['child'])
            stack.append(j['child'])
    unreached = [n for n in links if n not in seen]
    if unreached:
        raise RoverFileError(file, f'link {unreached[0]!r}',
                             'not reachable from base_link: the joints form a loop')
    return root.get('name', ''), links, children


def _build_bodies(file, links, children):
    """Merge fixed joints; return body records in topological (depth-first) order."""
    bodies = []
    frames = {}

    def new_body(link_name, joint):
        inert = _parse_inertial(file, link_name, links[link_name])
        if inert is None:
            raise RoverFileError(file, f'link {link_name!r}',
                                 'missing <inertial> (every base or moving link needs mass and inertia)')
        body = dict(link=link_name, joint=joint, mass=inert[0], com=inert[1], inertia=inert[2],
                    parent=-1 if joint is None else joint['_parent_body'],
                    rot=np.eye(3) if joint is None else joint['_rot'],
                    xyz=np.zeros(3) if joint is None else joint['_xyz'])
        index = len(bodies)
        bodies.append(body)
        frames[link_name] = (index, np.eye(3), np.zeros(3))
        walk(link_name, index, np.eye(3), np.zeros(3))

    def walk(link_name, body_index, rot, xyz):
        # rot, xyz: pose of link_name's frame in the body frame
        for j in children[link_name]:
            jrot = rot @ j['rot']
            jxyz = xyz + rot @ j['xyz']
            if j['type'] == 'fixed':
                inert = _parse_inertial(file, j['child'], links[j['child']])
                body = bodies[body_index]
                if inert is not None:
                    m, c, i = inert
                    body['mass'], body['com'], body['inertia'] = _combine(
                        body['mass'], body['com'], body['inertia'],
                        m, jxyz + jrot @ c, jrot @ i @ jrot.T)
                frames[j['child']] = (body_index, jrot, jxyz)
                walk(j['child'], body_index, jrot, jxyz)
            else:
                j['_parent_body'] = body_index
                j['_rot'] = jrot
                j['_xyz'] = jxyz
                new_body(j['child'], j)

    new_body('base_link', None)
    return bodies, frames


# ---------------------------------------------------------------- YAML

def _get(file, mapping, key, element, kind=float, default=None, required=False, positive=False,
         nonneg=False):
    if key not in mapping or mapping[key] is None:
        if required:
            raise RoverFileError(file, f'{element}.{key}', 'missing')
        return default
    val = mapping[key]
    try:
        if kind is int:
            if isinstance(val, bool) or float(val) != int(val):
                raise ValueError
            val = int(val)
        elif kind is float:
            if isinstance(val, bool):
                raise ValueError
            val = float(val)
        else:
            val = kind(val)
    except (TypeError, ValueError):
        raise RoverFileError(file, f'{element}.{key}', f'not a valid {kind.__name__}: {val!r}') from None
    if kind in (int, float):
        if not math.isfinite(val):
            raise RoverFileError(file, f'{element}.{key}', f'must be finite, got {val}')
        if positive and not val > 0:
            raise RoverFileError(file, f'{element}.{key}', f'must be positive, got {val}')
        if nonneg and val < 0:
            raise RoverFileError(file, f'{element}.{key}', f'must be non-negative, got {val}')
    return val


_TOP_KEYS = {'name', 'urdf', 'drive', 'couplings', 'wheels', 'steering', 'description',
             'command_limits', 'sensors'}   # sensors: read by core/sensors.py (IMU, wheel encoders)
_LIMIT_KEYS = {'max_velocity', 'max_acceleration', 'max_deceleration', 'max_jerk'}
_WHEEL_KEYS = {'name', 'link', 'joint', 'radius', 'width', 'lug_height', 'lug_count',
               'shearing_radius', 'deformation_radius', 'max_torque', 'max_speed', 'kp', 'ki'}
_STEER_KEYS = {'name', 'joint', 'lower', 'upper', 'max_rate', 'max_torque', 'kp', 'kd'}
_COUPLING_KEYS = {'joint', 'follows', 'ratio'}


def _check_keys(file, mapping, allowed, element):
    """Raise RoverFileError for keys of ``mapping`` not in ``allowed``.

    Top-level keys ending in ``_defaults`` are allowed: they hold YAML anchors
    merged into the wheel and steering entries.
    """
    unknown = sorted(str(k) for k in mapping
                     if k not in allowed and not (element == 'yaml' and str(k).endswith('_defaults')))
    if unknown:
        raise RoverFileError(file, f'{element}.{unknown[0]}' if element != 'yaml' else unknown[0],
                             f'unknown key (allowed: {", ".join(sorted(allowed))})')


def _rotation_nominal(bodies, i):
    """Pose (R, p) of body i in the base frame at q = 0."""
    R, p = np.eye(3), np.zeros(3)
    chain = []
    while i > 0:
        chain.append(i)
        i = bodies[i]['parent']
    for k in reversed(chain):
        p = p + R @ bodies[k]['xyz']
        R = R @ bodies[k]['rot']
    return R, p


def load_rover(name_or_path) -> RoverModel:
    """Load a rover by shipped name (``el_dorado_ii``, ``rocker_bogie_6w``) or YAML path.

    Raises ``FileNotFoundError`` when the name or file does not exist and
    ``RoverFileError`` (``ValueError``) naming the file and element for any
    invalid content.  See the README section *Rover description* for the
    file format.
    """
    source = resolve_named('rovers', name_or_path)
    try:
        doc = load_yaml(source.read_text())
    except yaml.YAMLError as exc:
        raise RoverFileError(source, 'yaml', f'not valid YAML: {one_line(exc)}') from None
    if not isinstance(doc, dict):
        raise RoverFileError(source, 'yaml', 'the top level must be a mapping')
    _check_keys(source, doc, _TOP_KEYS, 'yaml')
    name = str(doc.get('name') or source.stem)
    urdf_rel = doc.get('urdf')
    if not urdf_rel:
        raise RoverFileError(source, 'urdf', 'missing (path of the URDF, relative to this file)')
    urdf_path = (source.parent / str(urdf_rel)).resolve()
    if not urdf_path.is_file():
        raise RoverFileError(source, 'urdf', f'URDF file not found: {urdf_path}')
    urdf_xml = urdf_path.read_text()
    _, links, children = _parse_urdf(urdf_path, urdf_xml)
    bodies, frames = _build_bodies(urdf_path, links, children)

    nb = len(bodies)
    link_names = tuple(b['link'] for b in bodies)
    joint_names = tuple(b['joint']['name'] for b in bodies[1:])
    nq_full = nb - 1
    jidx = {n: k for k, n in enumerate(joint_names)}
    fixed_joint_names = {j['name'] for lst in children.values() for j in lst if j['type'] == 'fixed'}

    # couplings: q[joint] = ratio * q[follows]
    couplings = doc.get('couplings') or []
    if not isinstance(couplings, list):
        raise RoverFileError(source, 'couplings', 'must be a list')
    dependent = {}
    for k, c in enumerate(couplings):
        el = f'couplings[{k}]'
        if not isinstance(c, dict):
            raise RoverFileError(source, el, 'must be a mapping {joint, follows, ratio}')
        _check_keys(source, c, _COUPLING_KEYS, el)
        for key in ('joint', 'follows'):
            jn = c.get(key)
            if jn not in jidx:
                extra = ' (a fixed joint)' if jn in fixed_joint_names else ''
                raise RoverFileError(source, f'{el}.{key}', f'unknown movable joint {jn!r}{extra}')
        ratio = _get(source, c, 'ratio', el, required=True)
        if c['joint'] == c['follows']:
            raise RoverFileError(source, el, 'a joint cannot follow itself')
        if c['joint'] in dependent:
            raise RoverFileError(source, f'{el}.joint', f'joint {c["joint"]!r} is coupled twice')
        dependent[c['joint']] = (c['follows'], ratio)
    for dep, (master, _) in dependent.items():
        if master in dependent:
            raise RoverFileError(source, 'couplings',
                                 f'{dep!r} follows {master!r}, which itself follows another joint')
    coordinate_names = tuple(n for n in joint_names if n not in dependent)
    cidx = {n: k for k, n in enumerate(coordinate_names)}
    G = np.zeros((nq_full, len(coordinate_names)))
    for n in joint_names:
        if n in dependent:
            master, ratio = dependent[n]
            G[jidx[n], cidx[master]] = ratio
        else:
            G[jidx[n], cidx[n]] = 1.0
    nq = len(coordinate_names)

    def body_of_link(el, ln):
        if ln not in frames:
            raise RoverFileError(source, el, f'unknown link {ln!r}')
        return frames[ln][0]

    # wheels
    wheel_docs = doc.get('wheels')
    if not isinstance(wheel_docs, list) or not wheel_docs:
        raise RoverFileError(source, 'wheels', 'missing or empty (a list of wheels)')
    wheels, offsets = [], []
    for k, w in enumerate(wheel_docs):
        el = f'wheels[{k}]'
        if not isinstance(w, dict):
            raise RoverFileError(source, el, 'must be a mapping')
        wname = str(w.get('name') or '')
        if not wname:
            raise RoverFileError(source, f'{el}.name', 'missing')
        el = f'wheels[{k}] ({wname})'
        _check_keys(source, w, _WHEEL_KEYS, el)
        link = w.get('link')
        bi = body_of_link(f'{el}.link', link)
        if frames[link][0] == 0 or bodies[bi]['link'] != link:
            raise RoverFileError(source, f'{el}.link',
                                 f'link {link!r} must be moved by its own spin joint')
        spin = bodies[bi]['joint']
        jn = w.get('joint', spin['name'])
        if jn not in jidx:
            raise RoverFileError(source, f'{el}.joint', f'unknown movable joint {jn!r}')
        if jn != spin['name']:
            raise RoverFileError(source, f'{el}.joint',
                                 f'joint {jn!r} does not move link {link!r} (its joint is {spin["name"]!r})')
        if spin['type'] not in ('continuous', 'revolute'):
            raise RoverFileError(source, f'{el}.joint', 'a wheel spin joint must be continuous or revolute')
        if jn in dependent or any(m == jn for m, _ in dependent.values()):
            raise RoverFileError(source, f'{el}.joint', 'a wheel spin joint cannot be coupled')
        radius = _get(source, w, 'radius', el, required=True, positive=True)
        width = _get(source, w, 'width', el, required=True, positive=True)
        lug_h = _get(source, w, 'lug_height', el, default=0.0, nonneg=True)
        lug_n = _get(source, w, 'lug_count', el, kind=int, default=0, nonneg=True)
        r_s = _get(source, w, 'shearing_radius', el, default=radius + 0.5 * lug_h, positive=True)
        r_i = _get(source, w, 'deformation_radius', el, default=radius + 0.5 * lug_h, positive=True)
        for key, val in (('shearing_radius', r_s), ('deformation_radius', r_i)):
            if not radius - 1e-12 <= val <= radius + lug_h + 1e-12:
                raise RoverFileError(source, f'{el}.{key}',
                                     f'{val} must lie between radius {radius} and radius + lug_height '
                                     f'{radius + lug_h}')
        max_torque = _get(source, w, 'max_torque', el, default=spin['effort'], positive=True)
        max_speed = _get(source, w, 'max_speed', el, default=spin['velocity'], positive=True)
        if not (math.isfinite(max_torque) and math.isfinite(max_speed)):
            raise RoverFileError(source, el, 'max_torque and max_speed are needed '
                                 '(in the YAML or as the spin joint <limit effort velocity>)')
        kp = _get(source, w, 'kp', el, required=True, nonneg=True)
        ki = _get(source, w, 'ki', el, default=0.0, nonneg=True)
        wheels.append(WheelSpec(wname, link, bi, jn, jidx[jn], radius, width, lug_h, lug_n,
                                r_s, r_i, max_torque, max_speed, kp, ki))
        # wheel frame offset from the joint frame: y = axis, z = joint z made orthogonal
        y = bodies[bi]['joint']['axis']
        z = np.array([0.0, 0.0, 1.0]) - y[2] * y
        if np.linalg.norm(z) < 1e-6:
            z = np.array([1.0, 0.0, 0.0]) - y[0] * y
        z /= np.linalg.norm(z)
        offsets.append(np.column_stack([np.cross(y, z), y, z]))
    if len({w.name for w in wheels}) != len(wheels):
        raise RoverFileError(source, 'wheels', 'wheel names must be unique')
    if len({w.link for w in wheels}) != len(wheels):
        raise RoverFileError(source, 'wheels', 'two wheels name the same link')

    # steering
    steer_docs = doc.get('steering') or []
    if not isinstance(steer_docs, list):
        raise RoverFileError(source, 'steering', 'must be a list')
    steering, steer_pos = [], []
    wheel_steer = [-1] * len(wheels)
    for k, s in enumerate(steer_docs):
        el = f'steering[{k}]'
        if not isinstance(s, dict):
            raise RoverFileError(source, el, 'must be a mapping')
        jn = s.get('joint')
        if jn not in jidx:
            raise RoverFileError(source, f'{el}.joint', f'unknown movable joint {jn!r}')
        if jn in dependent:
            raise RoverFileError(source, f'{el}.joint', 'a steering joint cannot be a coupled follower')
        sname = str(s.get('name') or jn)
        el = f'steering[{k}] ({sname})'
        _check_keys(source, s, _STEER_KEYS, el)
        bi = jidx[jn] + 1
        rec = bodies[bi]['joint']
        if rec['type'] != 'revolute':
            raise RoverFileError(source, f'{el}.joint', 'a steering joint must be revolute (with limits)')
        lower = _get(source, s, 'lower', el, default=rec['lower'])
        upper = _get(source, s, 'upper', el, default=rec['upper'])
        if not lower < upper:
            raise RoverFileError(source, el, f'lower {lower} must be below upper {upper}')
        max_rate = _get(source, s, 'max_rate', el, default=rec['velocity'], positive=True)
        max_torque = _get(source, s, 'max_torque', el, default=rec['effort'], positive=True)
        if not (math.isfinite(max_rate) and math.isfinite(max_torque)):
            raise RoverFileError(source, el, 'max_rate and max_torque are needed')
        kp = _get(source, s, 'kp', el, required=True, nonneg=True)
        kd = _get(source, s, 'kd', el, default=0.0, nonneg=True)
        # which wheel descends from this joint
        steered = ''
        for wi, w in enumerate(wheels):
            b = w.link_index
            while b > 0 and b != bi:
                b = bodies[b]['parent']
            if b == bi:
                if steered:
                    raise RoverFileError(source, el, 'a steering joint must carry exactly one wheel')
                steered = w.name
                wheel_steer[wi] = len(steering)
        if not steered:
            raise RoverFileError(source, el, f'no wheel hangs below steering joint {jn!r}')
        steering.append(SteeringSpec(sname, jn, jidx[jn], lower, upper, max_rate, kp, kd,
                                     max_torque, steered))
        steer_pos.append(_rotation_nominal(bodies, bi)[1])

    drive = doc.get('drive', 'explicit_steering' if steering else 'skid_steer')
    if drive not in DRIVES:
        raise RoverFileError(source, 'drive', f'must be one of {DRIVES}, got {drive!r}')
    if drive == 'explicit_steering' and not steering:
        raise RoverFileError(source, 'drive', 'explicit_steering needs steering joints')

    def arr(key):
        return _ro([b[key] for b in bodies])

    joint_recs = [b['joint'] for b in bodies[1:]]
    model = RoverModel(
        name=name, source=source, urdf_path=urdf_path, urdf_xml=urdf_xml,
        link_names=link_names, joint_names=joint_names, coordinate_names=coordinate_names,
        nq_full=nq_full, nq=nq, nv=6 + nq, coupling=_ro(G),
        parent=_ro([b['parent'] for b in bodies], dtype=np.int64),
        joint_type=_ro([0] + [_MOVABLE[j['type']] for j in joint_recs], dtype=np.int64),
        origin_rotation=arr('rot'), origin_translation=arr('xyz'),
        axis=_ro([np.zeros(3)] + [j['axis'] for j in joint_recs]),
        mass=arr('mass'), com=arr('com'), inertia=arr('inertia'),
        joint_lower=_ro([j['lower'] for j in joint_recs]),
        joint_upper=_ro([j['upper'] for j in joint_recs]),
        joint_effort=_ro([j['effort'] for j in joint_recs]),
        joint_velocity=_ro([j['velocity'] for j in joint_recs]),
        wheels=tuple(wheels), steering=tuple(steering), drive=drive,
        total_mass=float(sum(b['mass'] for b in bodies)),
        wheel_radius=_ro([w.radius for w in wheels]),
        wheel_width=_ro([w.width for w in wheels]),
        wheel_lug_height=_ro([w.lug_height for w in wheels]),
        wheel_lug_count=_ro([w.lug_count for w in wheels], dtype=np.int64),
        wheel_shearing_radius=_ro([w.shearing_radius for w in wheels]),
        wheel_deformation_radius=_ro([w.deformation_radius for w in wheels]),
        wheel_link_index=_ro([w.link_index for w in wheels], dtype=np.int64),
        wheel_joint_index=_ro([w.joint_index for w in wheels], dtype=np.int64),
        wheel_frame_offset=_ro(offsets),
        wheel_position_nominal=_ro([_rotation_nominal(bodies, w.link_index)[1] for w in wheels]),
        wheel_steering_index=_ro(wheel_steer, dtype=np.int64),
        steering_position_nominal=_ro(np.reshape(steer_pos, (-1, 3))),
        frames={k: (v[0], _ro(v[1]), _ro(v[2])) for k, v in frames.items()},
        coupled=bool(dependent),
        command_limits=_command_limits(source, doc.get('command_limits')),
    )
    return model


def _command_limits(source, section) -> dict:
    """``command_limits: {linear: {...}, angular: {...}}`` of a rover file ->
    ``{'linear': AxisLimits, 'angular': AxisLimits}``; keys per axis:
    max_velocity, max_acceleration, max_deceleration, max_jerk (SI, > 0;
    0 or absent = no limit)."""
    from terrasim_ros.core.commands import AxisLimits
    out = {'linear': AxisLimits(), 'angular': AxisLimits()}
    if section is None:
        return out
    if not isinstance(section, dict):
        raise RoverFileError(source, 'command_limits', 'must be a mapping with linear and angular')
    _check_keys(source, section, {'linear', 'angular'}, 'command_limits')
    for axis, lim in section.items():
        el = f'command_limits.{axis}'
        if not isinstance(lim, dict):
            raise RoverFileError(source, el, 'must be a mapping')
        _check_keys(source, lim, _LIMIT_KEYS, el)
        vals = {}
        for k, v in lim.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise RoverFileError(source, f'{el}.{k}', f'must be a number >= 0 (0 = no limit), got {v!r}')
            vals[k] = math.inf if v == 0 else float(v)
        out[axis] = AxisLimits(**vals)
    return out
