"""The simulated sensors as ROS topics: ``imu`` (sensor_msgs/Imu) and ``wheel_odom`` (nav_msgs/Odometry).

:class:`SensorSuite` wraps :mod:`terrasim_ros.core.sensors` for the node and
for headless runs alike (so their bags hold the same sensor topics): it gives
the topic-table rows (:meth:`SensorSuite.topics`) and, per published
Snapshot, the messages due (:meth:`SensorSuite.messages`).

- ``imu``: frame ``base_frame`` (the IMU sits at the base_link origin, axes
  aligned); ``linear_acceleration`` = specific force (m/s^2),
  ``angular_velocity`` (rad/s) with their covariances (white noise plus the
  turn-on bias spread of the rover YAML's part); no orientation estimate
  (``orientation_covariance[0] = -1``, as sensor_msgs/Imu specifies).
- ``wheel_odom``: dead reckoning from the wheel encoders in ``odom_frame``,
  child ``base_frame``; it drifts with slip and skid.  Planar: z, roll and
  pitch carry :data:`~terrasim_ros.core.sensors.UNOBSERVED` variance.

Noise, bias and rate come from the ``sensors:`` section of the rover YAML
(defaults: Bosch BMI088 IMU, 4096-count wheel encoders).  When the engine is
reset (its step counter goes back) both sensors restart.
"""
from __future__ import annotations

import math

from geometry_msgs.msg import Quaternion, Vector3
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu as ImuMsg
from std_msgs.msg import Header

from terrasim_ros.core.sensors import Imu, WheelOdometry, load_sensor_specs
from terrasim_ros.rosbag import qos_profile

__all__ = ['SensorSuite', 'IMU', 'WHEEL_ODOM']

IMU = 'imu'
WHEEL_ODOM = 'wheel_odom'


def _stamp(time_s):
    from builtin_interfaces.msg import Time
    sec, nanosec = divmod(int(round(float(time_s) * 1e9)), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def _vec(v) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _flat(m) -> list:
    return [float(x) for x in m.ravel()]


class SensorSuite:
    """IMU and wheel odometry of one rover; either may be off.

    ``model``: the RoverModel (its ``source`` YAML gives the sensor specs);
    ``gravity`` (3,) m/s^2: the engine's; frames as the node's parameters.
    """

    def __init__(self, model, *, imu: bool = True, wheel_odom: bool = True,
                 gravity=(0.0, 0.0, -9.81), odom_frame: str = 'odom',
                 base_frame: str = 'base_link'):
        imu_spec, enc_spec = load_sensor_specs(model.source)
        self.imu = Imu(imu_spec, gravity=gravity) if imu else None
        self.odometry = WheelOdometry(model, enc_spec) if wheel_odom else None
        self.odom_frame = odom_frame
        self.base_frame = base_frame
        self._last_step = None

    IMU = IMU                #: topic names, as attributes for callers holding a suite
    WHEEL_ODOM = WHEEL_ODOM

    def topics(self) -> list:
        """Topic-table rows (:class:`~terrasim_ros.ros_messages.TopicSpec`) of the enabled sensors."""
        from terrasim_ros.ros_messages import TopicSpec
        qos = qos_profile('default')
        rows = []
        if self.imu is not None:
            s = self.imu.spec
            rows.append(TopicSpec(IMU, 'sensor_msgs/msg/Imu', qos, 'out',
                                  f'IMU at base_link ({s.part}): specific force m/s^2, angular '
                                  f'rate rad/s, {s.rate:g} Hz'))
        if self.odometry is not None:
            s = self.odometry.spec
            rows.append(TopicSpec(WHEEL_ODOM, 'nav_msgs/msg/Odometry', qos, 'out',
                                  f'wheel-encoder dead reckoning ({s.part}), drifts with slip, '
                                  f'{s.rate:g} Hz'))
        return rows

    def samples(self, snapshot) -> tuple:
        """Feed one Snapshot to the sensors: ``(ImuSample or None, OdometrySample or None)`` due now.

        A step counter that went back (the engine was reset) restarts both sensors first."""
        step = getattr(snapshot, 'step', None)
        if step is not None and self._last_step is not None and int(step) < self._last_step:
            for sensor in (self.imu, self.odometry):
                if sensor is not None:
                    sensor.reset()
        self._last_step = None if step is None else int(step)
        imu = self.imu.update(snapshot) if self.imu is not None else None
        odom = self.odometry.update(snapshot) if self.odometry is not None else None
        return imu, odom

    def imu_message(self, s) -> ImuMsg:
        """sensor_msgs/Imu of one :class:`~terrasim_ros.core.sensors.ImuSample`."""
        msg = ImuMsg(header=Header(stamp=_stamp(s.time), frame_id=self.base_frame))
        msg.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        msg.orientation_covariance[0] = -1.0
        msg.linear_acceleration = _vec(s.linear_acceleration)
        msg.linear_acceleration_covariance = _flat(s.linear_acceleration_covariance)
        msg.angular_velocity = _vec(s.angular_velocity)
        msg.angular_velocity_covariance = _flat(s.angular_velocity_covariance)
        return msg

    def odometry_message(self, o) -> Odometry:
        """nav_msgs/Odometry of one :class:`~terrasim_ros.core.sensors.OdometrySample`."""
        msg = Odometry(header=Header(stamp=_stamp(o.time), frame_id=self.odom_frame),
                       child_frame_id=self.base_frame)
        x, y, yaw = o.pose
        msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
        msg.pose.pose.orientation = Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw),
                                               w=math.cos(0.5 * yaw))
        msg.pose.covariance = _flat(o.pose_covariance)
        msg.twist.twist.linear = _vec((o.twist[0], o.twist[1], 0.0))
        msg.twist.twist.angular = _vec((0.0, 0.0, o.twist[2]))
        msg.twist.covariance = _flat(o.twist_covariance)
        return msg

    def messages(self, snapshot) -> list:
        """``(topic, message)`` of the samples due at this Snapshot (possibly none)."""
        imu, odom = self.samples(snapshot)
        out = []
        if imu is not None:
            out.append((IMU, self.imu_message(imu)))
        if odom is not None:
            out.append((WHEEL_ODOM, self.odometry_message(odom)))
        return out
