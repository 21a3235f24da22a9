"""PNG plots of a run, drawn from its bag (matplotlib, Agg backend).

:func:`plot_data` extracts what the plots show from a bag (numpy arrays, so
summaries and tests can use the same numbers); :func:`plot_bag` draws:

- ``path.png``: the odometry path over the terrain (a DEM given by the caller,
  else the bag's ``terrain`` Marker, else the path alone);
- ``slip.png``, ``sinkage.png`` (mm), ``normal_forces.png`` (wrench force z,
  F_N, N), one line per wheel;
- ``attitude.png``: body roll, pitch, yaw (deg, R = Rz(yaw) Ry(pitch) Rx(roll));
- ``suspension.png``: joints whose name contains rocker, suspension, bogie or
  differential, or else every non-wheel joint (rad).

Topics are found by type and name suffix, so namespaced bags work too.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from terrasim_ros.core.spatial import quat_to_matrix
from terrasim_ros.rosbag import BagError, read_messages, read_series

__all__ = ['PlotData', 'plot_data', 'plot_bag', 'suspension_joints', 'rpy_from_quaternions']

_WHEEL_TOPIC = re.compile(r'(?:^|/)wheels/([^/]+)/(wrench|slip|skid_angle|sinkage)$')
_SUSPENSION_WORDS = ('rocker', 'suspension', 'bogie', 'differential')


@dataclass
class PlotData:
    """What the plots show, from one bag.  Times in s, angles in rad, lengths in m, forces in N.

    ``path``: (t (n,), xyz (n, 3)) or None; ``attitude``: (t, rpy (n, 3)) or
    None; ``wheels``: wheel names in bag order; ``slip``, ``skid``,
    ``sinkage``, ``normal_force``: {wheel: (t, values (n,))};
    ``suspension``: (t, names, positions (n, k)) or None; ``terrain``: None,
    ``('dem', heights (ny, nx), extent (x0, x1, y0, y1))`` or
    ``('mesh', vertices (m, 3))`` (triangle list).
    """

    path: Any = None
    attitude: Any = None
    wheels: list = field(default_factory=list)
    slip: dict = field(default_factory=dict)
    skid: dict = field(default_factory=dict)
    sinkage: dict = field(default_factory=dict)
    #: {wheel: 'wheel_1 (front left)'} when the bag names a loadable rover
    labels: dict = field(default_factory=dict)
    normal_force: dict = field(default_factory=dict)
    suspension: Any = None
    terrain: Any = None


def rpy_from_quaternions(quaternions: np.ndarray) -> np.ndarray:
    """(n, 3) roll, pitch, yaw (rad) of (n, 4) xyzw quaternions, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    q = np.asarray(quaternions, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    m = quat_to_matrix(q)
    roll = np.arctan2(m[..., 2, 1], m[..., 2, 2])
    pitch = np.arcsin(np.clip(-m[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(m[..., 1, 0], m[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def suspension_joints(joint_names, wheel_names=()) -> list[int]:
    """Indices of the suspension joints among ``joint_names``.

    Joints whose name contains rocker, suspension, bogie or differential;
    if there are none, every joint that is not a wheel joint (a name
    containing 'wheel' or one of ``wheel_names``) nor a steering joint.
    """
    names = [str(n) for n in joint_names]
    picked = [i for i, n in enumerate(names) if any(w in n.lower() for w in _SUSPENSION_WORDS)]
    if picked:
        return picked

    def is_wheel(n):
        low = n.lower()
        return 'wheel' in low or 'steer' in low or any(w and w in n for w in wheel_names)
    return [i for i, n in enumerate(names) if not is_wheel(n)]


def plot_data(bag: str | os.PathLike, *, dem=None) -> PlotData:
    """Read a bag (directory or .mcap) and extract the plotted series.

    ``dem``: an object with ``heights (ny, nx)``, ``origin`` and
    ``resolution`` (a terrasim DEM) drawn under the path instead of the
    bag's terrain Marker.  Raises BagError if the bag holds none of the
    plotted topics.
    """
    series = read_series(bag)
    data = PlotData()
    odom = [s for s in series.values() if s.type_name == 'nav_msgs/msg/Odometry']
    if odom:
        o = odom[0]
        data.path = (o.time, o.fields['position'])
        data.attitude = (o.time, rpy_from_quaternions(o.fields['orientation']))
    per_wheel: dict[str, dict[str, Any]] = {}
    for topic, s in series.items():
        match = _WHEEL_TOPIC.search(topic)
        if not match:
            continue
        wheel, kind = match.groups()
        if wheel not in data.wheels:
            data.wheels.append(wheel)
        per_wheel.setdefault(kind, {})[wheel] = s
    for kind, target in (('slip', data.slip), ('skid_angle', data.skid),
                         ('sinkage', data.sinkage)):
        for wheel, s in per_wheel.get(kind, {}).items():
            if 'data' in s.fields:
                target[wheel] = (s.time, s.fields['data'])
    for wheel, s in per_wheel.get('wrench', {}).items():
        data.normal_force[wheel] = (s.time, s.fields['force'][:, 2])
    joints = [s for s in series.values() if s.type_name == 'sensor_msgs/msg/JointState']
    if joints and 'position' in joints[0].fields:
        j = joints[0]
        idx = suspension_joints(j.fields['names'], data.wheels)
        if idx:
            data.suspension = (j.time, [j.fields['names'][i] for i in idx],
                               j.fields['position'][:, idx])
    if dem is not None:
        heights = np.asarray(dem.heights, dtype=float)
        x0, y0 = (float(v) for v in dem.origin)
        res = float(dem.resolution)
        ny, nx = heights.shape
        data.terrain = ('dem', heights, (x0, x0 + (nx - 1) * res, y0, y0 + (ny - 1) * res))
    else:
        markers = [s.topic for s in series.values()
                   if s.type_name == 'visualization_msgs/msg/Marker'
                   and s.topic.rsplit('/', 1)[-1] == 'terrain']
        if markers:
            last = None
            for _, _, msg in read_messages(bag, topics=markers[:1]):
                last = msg
            if last is not None and last.type == last.TRIANGLE_LIST and len(last.points) >= 3:
                pts = np.array([[p.x, p.y, p.z] for p in last.points])
                data.terrain = ('mesh', pts[:len(pts) - len(pts) % 3])
    data.labels = _wheel_labels(bag, data.wheels)
    if data.path is None and not data.wheels and data.suspension is None:
        raise BagError(f'bag {bag} has no odometry, wheel or joint-state topics to plot')
    return data


def position_labels(positions) -> list[str]:
    """'front left', 'middle right', 'rear left', ... for wheel positions (n, 3) in the base frame.

    Axles are the wheels' x positions grouped within 5 cm, front (largest x)
    first: two axles are front/rear, three front/middle/rear, more
    ``axle 1..k``; the side is the sign of y (left = +y, REP 103).
    """
    pos = np.asarray(positions, dtype=float).reshape(-1, 3)
    xs = sorted(pos[:, 0], reverse=True)
    axles = []
    for x in xs:
        if not axles or axles[-1] - x > 0.05:
            axles.append(x)
    names = {1: ['centre'], 2: ['front', 'rear'], 3: ['front', 'middle', 'rear']}.get(
        len(axles), [f'axle {k + 1}' for k in range(len(axles))])
    out = []
    for x, y in pos[:, :2]:
        k = min(range(len(axles)), key=lambda i: abs(axles[i] - x))
        side = 'left' if y > 1e-6 else 'right' if y < -1e-6 else 'centre'
        out.append(f'{names[k]} {side}')
    return out


def _wheel_labels(bag, wheels) -> dict:
    """{wheel: 'wheel_1 (front left)'} from the rover named in the bag's metadata, else {}."""
    try:
        from terrasim_ros.core.rover import load_rover
        from terrasim_ros.rosbag import read_metadata
        rover = read_metadata(bag).get('custom_data', {}).get('rover')
        if not rover:
            return {}
        model = load_rover(rover)
    except Exception:  # noqa: BLE001 - labels are a nicety; names alone still plot
        return {}
    names = list(model.wheel_names)
    where = dict(zip(names, position_labels(model.wheel_position_nominal)))
    return {w: (w if where[w].replace(' ', '_') == w else f'{w} ({where[w]})')
            for w in wheels if w in where}


def _figure(title, ylabel):
    import matplotlib
    matplotlib.use('Agg', force=False)
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=100)
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.12, top=0.92)
    ax.set_title(title)
    ax.set_xlabel('time (s)')
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt
    fig.savefig(path)
    plt.close(fig)
    return path


def _per_wheel(out, name, title, ylabel, series, scale=1.0, labels=None):
    fig, ax = _figure(title, ylabel)
    for wheel, (t, v) in series.items():
        ax.plot(t, np.asarray(v) * scale, label=(labels or {}).get(wheel, wheel), lw=1.2)
    ax.legend(loc='best', fontsize='small', ncol=2)
    return _save(fig, out / name)


def plot_bag(bag: str | os.PathLike, out_dir: str | os.PathLike, *, dem=None,
             title: str | None = None) -> dict[str, Path]:
    """Draw the PNG plots of ``bag`` into ``out_dir`` (created); returns {plot name: path}.

    Plots whose data the bag lacks are skipped.  See the module docstring.
    """
    import matplotlib
    matplotlib.use('Agg', force=False)
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    data = plot_data(bag, dem=dem)
    out = Path(out_dir).expanduser()
    out.mkdir(parents=True, exist_ok=True)
    label = title or Path(bag).name
    made: dict[str, Path] = {}
    if data.path is not None:
        t, xyz = data.path
        fig, ax = plt.subplots(figsize=(7, 6), dpi=100)
        fig.subplots_adjust(left=0.1, right=0.98, bottom=0.09, top=0.9)
        if data.terrain is not None and data.terrain[0] == 'dem':
            _, heights, extent = data.terrain
            im = ax.imshow(heights, origin='lower', extent=extent, cmap='terrain',
                           interpolation='bilinear')
            fig.colorbar(im, ax=ax, label='terrain height (m)')
        elif data.terrain is not None:
            pts = data.terrain[1]
            tri = Triangulation(pts[:, 0], pts[:, 1], np.arange(len(pts)).reshape(-1, 3))
            im = ax.tripcolor(tri, pts[:, 2], cmap='terrain', shading='gouraud')
            fig.colorbar(im, ax=ax, label='terrain height (m)')
        ax.plot(xyz[:, 0], xyz[:, 1], color='crimson', lw=1.8, label='path (odom)')
        ax.plot(xyz[0, 0], xyz[0, 1], 'o', color='white', mec='k', label='start')
        ax.plot(xyz[-1, 0], xyz[-1, 1], 's', color='k', label='end')
        length = float(np.sum(np.linalg.norm(np.diff(xyz[:, :2], axis=0), axis=1)))
        # Two lines: a long bag name no longer runs off the figure's left edge.
        ax.set_title(f'{label}\npath over terrain ({length:.2f} m in {t[-1] - t[0]:.1f} s)',
                     fontsize='medium')
        ax.set_xlabel('x (m)')
        ax.set_ylabel('y (m)')
        # Zoom to the path (a margin of 0.3 m, about a rover, or half its size): a short run
        # on a large map is otherwise a dot.
        lo, hi = xyz[:, :2].min(axis=0), xyz[:, :2].max(axis=0)
        centre, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))
        half = half + max(0.3, 0.5 * half)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_aspect('equal', adjustable='box')
        ax.legend(loc='best', fontsize='small')
        made['path'] = _save(fig, out / 'path.png')
        fig, ax = _figure(f'{label}: body attitude', 'angle (deg)')
        ta, rpy = data.attitude
        for k, name in enumerate(('roll', 'pitch', 'yaw')):
            ax.plot(ta, np.degrees(np.unwrap(rpy[:, k]) if k == 2 else rpy[:, k]), label=name)
        ax.legend(loc='best')
        made['attitude'] = _save(fig, out / 'attitude.png')
    if data.slip:
        made['slip'] = _per_wheel(out, 'slip.png', f'{label}: slip ratio', 'slip (-)', data.slip,
                                  labels=data.labels)
    if data.sinkage:
        made['sinkage'] = _per_wheel(out, 'sinkage.png', f'{label}: sinkage', 'sinkage (mm)',
                                     data.sinkage, 1000.0, labels=data.labels)
    if data.normal_force:
        made['normal_forces'] = _per_wheel(out, 'normal_forces.png',
                                           f'{label}: normal force F_N (wrench z)', 'F_N (N)',
                                           data.normal_force, labels=data.labels)
    if data.suspension is not None:
        t, names, pos = data.suspension
        fig, ax = _figure(f'{label}: suspension joint angles', 'angle (deg)')
        for k, name in enumerate(names):
            ax.plot(t, np.degrees(pos[:, k]), label=name)
        ax.legend(loc='best', fontsize='small')
        made['suspension'] = _save(fig, out / 'suspension.png')
    return made
