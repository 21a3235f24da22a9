"""Prediction -> ROS messages (standard types), and ROS messages -> predictor inputs.

Used by the ``predictor`` node; imports message packages, not rclpy.

- :func:`path_message` (nav_msgs/Path), :func:`effect_odometry` (nav_msgs/Odometry
  at ``t_eff``, pose covariance from the envelope), :func:`envelope_markers`
  (visualization_msgs/MarkerArray), :func:`risk_status` (diagnostic_msgs);
- :func:`telemetry_from_messages` (Odometry + JointState + per-wheel values);
- :func:`plan_from_trajectory`: a what-if request as
  trajectory_msgs/MultiDOFJointTrajectory (``points[i].velocities[0]`` = the
  body twist held from ``points[i].time_from_start`` to the next point's;
  the last point's ``time_from_start`` is the plan's end, its twist unused
  unless it is the only point).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry, Path
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from terrasim_ros.predictive.telemetry import Telemetry
from terrasim_ros.ros_messages import stamp

NS = 'terrasim_predictor'


def seconds(t) -> float:
    """builtin_interfaces Time/Duration -> float seconds."""
    return float(t.sec) + 1e-9 * float(t.nanosec)


def _stamp(t: float):
    return stamp(max(0.0, float(t)))


def path_message(poses: np.ndarray, times: np.ndarray, frame: str, header_time: float) -> Path:
    """nav_msgs/Path of ``poses`` (k, 7) [x y z qx qy qz qw] stamped at ``times`` (k,) s."""
    msg = Path(header=Header(stamp=_stamp(header_time), frame_id=frame))
    for p, t in zip(poses, times):
        ps = PoseStamped(header=Header(stamp=_stamp(t), frame_id=frame))
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (float(v) for v in p[:3])
        o = ps.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in p[3:7])
        msg.poses.append(ps)
    return msg


def effect_odometry(pred, frame: str, base_frame: str) -> Odometry:
    """nav_msgs/Odometry at ``t_eff``: the nominal pose, the base-frame twist; the
    pose covariance has (r/2)^2 on x and y, r the envelope radius (a disc of
    about two standard deviations)."""
    p = pred.effect_pose
    msg = Odometry(header=Header(stamp=_stamp(pred.t_eff), frame_id=frame), child_frame_id=base_frame)
    pp = msg.pose.pose
    pp.position.x, pp.position.y, pp.position.z = (float(v) for v in p[:3])
    pp.orientation.x, pp.orientation.y, pp.orientation.z, pp.orientation.w = (float(v) for v in p[3:7])
    var = (float(pred.envelope_radius[pred.i_eff]) / 2.0) ** 2
    cov = [0.0] * 36
    cov[0] = cov[7] = var
    msg.pose.covariance = cov
    tw = pred.effect_twist
    msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.linear.z = (float(v) for v in tw[:3])
    msg.twist.twist.angular.x, msg.twist.twist.angular.y, msg.twist.twist.angular.z = \
        (float(v) for v in tw[3:])
    return msg


def _color(r, g, b, a=1.0):
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def envelope_markers(pred, frame: str, *, stale: bool = False, ns: str = NS) -> MarkerArray:
    """visualization_msgs/MarkerArray of the envelope: ``envelope`` (id 0,
    LINE_LIST: the disc of radius ``envelope_radius[i]`` about the nominal xy at
    every sample time, 16 segments each, z at the nominal height), ``effect``
    (id 1, LINE_STRIP: the disc at ``t_eff``), ``members`` (id 2, LINE_LIST:
    each member's path) and ``status`` (id 3, TEXT_VIEW_FACING: ``STALE`` or
    the time to the first violation).  Grey when ``stale``."""
    hdr = Header(stamp=_stamp(pred.now), frame_id=frame)
    base = _color(0.6, 0.6, 0.6, 0.5) if stale else _color(1.0, 0.6, 0.0, 0.5)
    nom = pred.nominal
    ang = np.linspace(0.0, 2.0 * math.pi, 17)
    env = Marker(header=hdr, ns=ns, id=0, type=Marker.LINE_LIST, action=Marker.ADD, color=base)
    env.scale.x = 0.01
    env.pose.orientation.w = 1.0
    step = max(1, len(pred.times) // 40)
    for i in list(range(0, len(pred.times), step)) + [len(pred.times) - 1]:
        c, r = nom[i], float(pred.envelope_radius[i])
        ring = [Point(x=float(c[0] + r * math.cos(a)), y=float(c[1] + r * math.sin(a)), z=float(c[2]))
                for a in ang]
        for a, b in zip(ring[:-1], ring[1:]):
            env.points += [a, b]
    eff = Marker(header=hdr, ns=ns, id=1, type=Marker.LINE_STRIP, action=Marker.ADD,
                 color=_color(0.6, 0.6, 0.6) if stale else _color(1.0, 0.2, 0.0))
    eff.scale.x = 0.02
    eff.pose.orientation.w = 1.0
    c, r = nom[pred.i_eff], float(pred.envelope_radius[pred.i_eff])
    eff.points = [Point(x=float(c[0] + r * math.cos(a)), y=float(c[1] + r * math.sin(a)), z=float(c[2]))
                  for a in ang]
    mem = Marker(header=hdr, ns=ns, id=2, type=Marker.LINE_LIST, action=Marker.ADD,
                 color=_color(0.2, 0.4, 1.0, 0.4))
    mem.scale.x = 0.005
    mem.pose.orientation.w = 1.0
    for m in range(1, pred.poses.shape[0]):
        pts = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in pred.poses[m, ::step]]
        for a, b in zip(pts[:-1], pts[1:]):
            mem.points += [a, b]
    txt = Marker(header=hdr, ns=ns, id=3, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD,
                 color=_color(1.0, 1.0, 1.0))
    txt.scale.z = 0.15
    txt.pose.position.x, txt.pose.position.y = float(c[0]), float(c[1])
    txt.pose.position.z = float(c[2]) + 0.5
    txt.pose.orientation.w = 1.0
    risk = pred.risk
    txt.text = 'STALE' if stale else (
        f'{risk.violation} in {risk.time_to_violation:.1f} s' if risk.violation else 'ok')
    return MarkerArray(markers=[env, eff, mem, txt])


def risk_status(pred, name: str, hardware_id: str, *, uplink: float, downlink: float,
                extra: Optional[dict] = None) -> DiagnosticStatus:
    """diagnostic_msgs/DiagnosticStatus of one tick: level from the risk (OK; WARN
    a limit reached by some member, or stale telemetry; ERROR reached by the
    nominal prediction) and the numbers as key/values (SI; angles also in deg)."""
    r = pred.risk
    level = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR)[r.level]
    if pred.stale:
        level = max(level, DiagnosticStatus.WARN)
    if pred.stale:
        msg = f'stale telemetry ({pred.telemetry_age:.2f} s old)'
    elif r.violation:
        msg = f'{r.violation} limit in {r.time_to_violation:.2f} s'
    else:
        msg = 'ok'
    values = {
        'telemetry_age': f'{pred.telemetry_age:.3f}', 'stale': str(bool(pred.stale)).lower(),
        'uplink_latency': f'{uplink:.3f}', 'downlink_latency': f'{downlink:.3f}',
        'effect_time': f'{pred.t_eff:.3f}',
        'peak_sinkage_ratio': f'{r.peak_sinkage_ratio:.4f}', 'peak_slip': f'{r.peak_slip:.4f}',
        'peak_tilt': f'{r.peak_tilt:.4f}', 'peak_tilt_deg': f'{math.degrees(r.peak_tilt):.2f}',
        'stability_limit': f'{r.stability_limit:.4f}',
        'stability_limit_deg': f'{math.degrees(r.stability_limit):.2f}',
        'tilt_ratio': f'{r.tilt_ratio:.4f}', 'immobilised_members': str(r.immobilised),
        'failed_members': str(r.failed), 'ensemble': str(pred.poses.shape[0]),
        'time_to_violation': f'{r.time_to_violation:.3f}', 'violation': r.violation,
        'nominal_violation': r.nominal.get('violation', ''),
        'nominal_immobilised': str(bool(r.nominal.get('immobilised', False))).lower(),
        'envelope_radius_at_effect': f'{float(pred.envelope_radius[pred.i_eff]):.4f}',
        'predict_ms': f'{1e3 * pred.wall_s:.1f}', 'engine_steps': str(pred.member_steps),
    }
    for key, f in (getattr(pred, 'soil_factors', None) or {}).items():
        values[f'soil_factor_{key}'] = f'{f:.4f}'          # online calibration (x operator's soil)
    cal = getattr(pred, 'calibration', None)
    if cal is not None:
        for key, sd in zip(pred.soil_factors, cal.sd):
            values[f'soil_factor_{key}_log_sd'] = f'{float(sd):.4f}'
        values['calibration'] = cal.skipped or (f'updated from {cal.t0:.2f}-{cal.t1:.2f} s, '
                                                f'misfit {cal.cost0:.3g}')
    values.update(extra or {})
    return DiagnosticStatus(level=level, name=name, message=msg, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def telemetry_from_messages(odom: Odometry, joints=None, wheels: Optional[dict] = None,
                            wheel_names=()) -> Telemetry:
    """A :class:`Telemetry` from nav_msgs/Odometry (twist in the base frame),
    an optional sensor_msgs/JointState and per-wheel {leaf: {wheel: value}}
    (leaves ``sinkage``, ``slip``, ``skid_angle``; used only when every wheel has one)."""
    p, o = odom.pose.pose.position, odom.pose.pose.orientation
    v, w = odom.twist.twist.linear, odom.twist.twist.angular
    kw = {}
    if joints is not None:
        n = len(joints.name)
        kw = dict(joint_names=tuple(joints.name), joint_positions=np.array(joints.position, dtype=float),
                  joint_velocities=np.array(joints.velocity, dtype=float) if len(joints.velocity) == n
                  else np.zeros(n),
                  joint_efforts=np.array(joints.effort, dtype=float) if len(joints.effort) == n else None)
    for leaf, key in (('sinkage', 'sinkage'), ('slip', 'slip'), ('skid_angle', 'skid')):
        vals = (wheels or {}).get(leaf, {})
        if wheel_names and all(wn in vals for wn in wheel_names):
            kw[key] = np.array([vals[wn] for wn in wheel_names], dtype=float)
    return Telemetry(seconds(odom.header.stamp), np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w]),
                     np.array([v.x, v.y, v.z]), np.array([w.x, w.y, w.z]), **kw)


def plan_from_trajectory(msg) -> list:
    """[(duration s, 'twist', (v_x, w_z))] of a MultiDOFJointTrajectory what-if request
    (see the module docstring); raises ValueError naming the point."""
    pts = list(msg.points)
    if not pts:
        raise ValueError('what-if request: no points')
    ts = [seconds(p.time_from_start) for p in pts]
    if any(not math.isfinite(t) for t in ts) or any(b < a for a, b in zip(ts, ts[1:])):
        raise ValueError(f'what-if request: time_from_start must be finite and ascending, got {ts}')
    plan = []
    for i, p in enumerate(pts):
        if not p.velocities:
            raise ValueError(f'what-if request: point {i} has no velocities[0] (body twist)')
        tw = p.velocities[0]
        vx, wz = float(tw.linear.x), float(tw.angular.z)
        if not (math.isfinite(vx) and math.isfinite(wz)):
            raise ValueError(f'what-if request: point {i} twist ({vx}, {wz}) is not finite')
        if i + 1 < len(pts):
            plan.append((ts[i + 1] - ts[i], 'twist', (vx, wz)))
        elif len(pts) == 1:
            plan.append((ts[0], 'twist', (vx, wz)))
    if sum(d for d, _, _ in plan) <= 0:
        raise ValueError('what-if request: the plan lasts 0 s')
    return plan


def duration(t: float) -> Duration:
    sec = int(math.floor(t))
    return Duration(sec=sec, nanosec=int(round((t - sec) * 1e9)))
