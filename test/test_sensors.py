"""The simulated IMU and wheel odometry (core/sensors.py) on the real engine.

- IMU at rest on a slope: the specific force is gravity rotated into the body
  frame (R^T (0, 0, g)), to the noise the datasheet density gives, and its
  pitch component is the slope's sine (the terrain, an independent source).
- Wheel odometry over a skid-steer turn: the dead-reckoned distance differs
  from the true one by the factor that the wheels' slip ratio predicts, the
  dead-reckoned yaw exceeds the true yaw (skid), and the error stays within
  a few sigma of the reported covariance.
"""
import math

import numpy as np
import pytest

from terrasim_ros.core import engine
from terrasim_ros.core.rover import load_rover
from terrasim_ros.core.sensors import (EncoderSpec, Imu, ImuSpec, SensorFileError,
                                       WheelOdometry, load_sensor_specs, specific_force)
from terrasim_ros.core.soil import load_soil
from terrasim_ros.core.terrain import terrain_from_spec

PUBLISH = 0.02       # s between snapshots, as at the node's default 50 Hz


def run(sim, seconds, every=PUBLISH):
    steps = max(1, int(round(every / sim.dt)))
    out = []
    for _ in range(int(round(seconds / every))):
        sim.step(steps)
        out.append(sim.snapshot())
    return out


def yaw_of(q):
    return math.atan2(2 * (q[3] * q[2] + q[0] * q[1]), 1 - 2 * (q[1] ** 2 + q[2] ** 2))


def test_specific_force_identity():
    # free fall reads zero; at rest, level, +g up
    g = np.array([0.0, 0.0, -9.81])
    assert np.allclose(specific_force([0, 0, 0, 1], g, g), 0.0)
    assert np.allclose(specific_force([0, 0, 0, 1], [0, 0, 0], g), [0, 0, 9.81])
    # rolled 90 deg about x: "up" is the body's -y... R^T (0,0,g)
    s = math.sqrt(0.5)
    assert np.allclose(specific_force([s, 0, 0, s], [0, 0, 0], g), [0, 9.81, 0], atol=1e-12)


def test_imu_at_rest_on_a_slope_reads_rotated_gravity_to_its_noise():
    slope = 6.0
    sim = engine.Simulator(load_rover('el_dorado_ii'), load_soil('toyoura_flat'),
                           terrain_from_spec(f'slope:{slope}'))
    sim.reset(0.0, 0.0, 0.0)
    sim.set_wheel_speeds(np.zeros(4))
    run(sim, 1.0)                                      # settle
    spec = ImuSpec(rate=50.0, accel_bias=0.0, gyro_bias=0.0, seed=3)
    imu = Imu(spec, gravity=engine.GRAVITY)
    samples = [s for s in (imu.update(snap) for snap in run(sim, 1.0)) if s is not None]
    assert len(samples) >= 45
    f = np.array([s.linear_acceleration for s in samples])
    w = np.array([s.angular_velocity for s in samples])
    last = sim.snapshot()
    g = float(np.linalg.norm(engine.GRAVITY))
    from terrasim_ros.core.spatial import quat_to_matrix
    rot = quat_to_matrix(np.asarray(last.base_quaternion))
    expected = rot.T @ np.array([0.0, 0.0, g])
    n = len(samples)
    # noise: each axis N(0, sigma); the mean is within 4 sigma / sqrt(n) (+ the tiny creep)
    tol = 4.0 * imu.accel_sigma / math.sqrt(n) + 2e-3
    assert np.allclose(f.mean(axis=0), expected, atol=tol), (f.mean(axis=0), expected, tol)
    assert f.std(axis=0) == pytest.approx([imu.accel_sigma] * 3, rel=0.3)
    assert np.allclose(w.mean(axis=0), 0.0, atol=4.0 * imu.gyro_sigma / math.sqrt(n) + 1e-3)
    # independent of the engine's attitude: facing uphill (+x), the accelerometer's x axis
    # reads +g sin(slope) (the ground holds the rover against sliding back), z g cos(slope),
    # to 1.5 deg (the chassis sits a little off the plane's tilt on its wheels)
    pitch = math.atan2(f.mean(axis=0)[0], f.mean(axis=0)[2])
    assert math.degrees(pitch) == pytest.approx(slope, abs=1.5)
    assert np.linalg.norm(f.mean(axis=0)) == pytest.approx(g, abs=tol * 2)


def test_imu_bias_is_constant_and_drawn_from_the_spec():
    imu_a = Imu(ImuSpec(seed=1))
    imu_b = Imu(ImuSpec(seed=1))
    assert np.array_equal(imu_a.accel_bias, imu_b.accel_bias)
    assert np.all(np.abs(imu_a.gyro_bias) < 5 * ImuSpec().gyro_bias)


def test_skid_steer_turn_odometry_drifts_as_slip_predicts():
    model = load_rover('el_dorado_ii')
    sim = engine.Simulator(model, load_soil('toyoura_flat'), terrain_from_spec('flat'))
    sim.reset(0.0, 0.0, 0.0)
    odo = WheelOdometry(model, EncoderSpec(rate=50.0))
    first = sim.snapshot()
    odo.update(first)
    sim.set_body_twist(0.25, 0.4)
    est, slips, arcs, truth, poses = None, [], [], [], []
    prev = first
    for snap in run(sim, 4.0):
        out = odo.update(snap)
        if out is not None:
            est = out
            poses.append(est.pose[:2])
        # the wheels' arc length (r_s, the radius slip is defined with) and the true path
        dt = snap.time - prev.time
        arcs.append(float(np.mean(np.abs(snap.wheel_speeds))) * dt)
        slips.append(float(np.mean(snap.slip)))
        truth.append(np.linalg.norm(np.asarray(snap.base_position[:2]) -
                                    np.asarray(prev.base_position[:2])))
        prev = snap
    last = prev
    assert est is not None
    true_dist = float(np.sum(truth))
    x0, y0 = first.base_position[:2]
    # dead-reckoned path length: integrate the estimate's speed
    # (use the final pose: the path is an arc; compare arc lengths via the twist history)
    r = float(model.wheel_radius[0])
    r_s = float(model.wheel_shearing_radius[0])
    s_mean = float(np.average(slips, weights=arcs))
    wheel_arc = float(np.sum(arcs))
    odo_dist = float(np.sum(np.linalg.norm(np.diff(poses, axis=0), axis=1)))
    # slip s = 1 - v / (r_s omega): the true path is (1 - s) r_s * wheel arc
    assert true_dist == pytest.approx((1.0 - s_mean) * r_s * wheel_arc, rel=0.15)
    assert s_mean > 0.005                          # the rover does slip
    # yaw: skid-steering turns with skid, so the wheels "see" more yaw than happens
    yaw_true = yaw_of(last.base_quaternion) - yaw_of(first.base_quaternion)
    yaw_odo = est.pose[2]
    assert yaw_true > 0.5 and yaw_odo > yaw_true * 1.05, (yaw_odo, yaw_true)
    # and the odometry position error is within 3 sigma of its own covariance
    err = math.hypot(est.pose[0] - last.base_position[0], est.pose[1] - last.base_position[1])
    sigma = math.sqrt(est.pose_covariance[0, 0] + est.pose_covariance[1, 1])
    yaw_sigma = math.sqrt(est.pose_covariance[5, 5])
    assert err < 3.0 * sigma, (err, sigma)
    assert abs(yaw_odo - yaw_true) < 3.0 * yaw_sigma, (yaw_odo - yaw_true, yaw_sigma)
    # the dead-reckoned distance is r * wheel arc (r = the rim radius the odometry
    # assumes); the true one (1 - s) r_s * wheel arc: their ratio is slip's prediction
    assert odo_dist / true_dist == pytest.approx(r / ((1.0 - s_mean) * r_s), rel=0.1)


def test_sensor_section_of_the_rover_yaml(tmp_path):
    imu, enc = load_sensor_specs(load_rover('el_dorado_ii').source)
    assert 'BMI088' in imu.part and enc.counts_per_revolution > 0
    bad = tmp_path / 'r.yaml'
    bad.write_text('sensors: {imu: {rate: -1}}\n')
    with pytest.raises(SensorFileError, match='sensors.imu.rate'):
        load_sensor_specs(bad)
    bad.write_text('sensors: {imu: {nois: 1}}\n')
    with pytest.raises(SensorFileError, match='unknown'):
        load_sensor_specs(bad)


@pytest.mark.parametrize('rover', ['el_dorado_ii', 'rocker_bogie_6w'])
def test_odometry_twist_is_the_least_squares_fit_and_the_imu_the_specific_force(rover):
    """The twist fit (a cached pseudo-inverse, issue 10) is numpy's lstsq of the
    rolling-speed equations to rounding, on a drive with steering changes; the
    IMU's true specific force is specific_force() of the same velocity change, bit for bit."""
    model = load_rover(rover)
    sim = engine.Simulator(model, load_soil('toyoura_flat'), terrain_from_spec('random:0'))
    odo = WheelOdometry(model)
    imu = Imu(gravity=engine.GRAVITY)
    xy = np.asarray(model.wheel_position_nominal, float)[:, :2]
    names = list(model.joint_names)
    steer_of = np.asarray(model.wheel_steering_index, int)
    steer_joint = [names.index(s.joint) for s in model.steering]
    sim.set_body_twist(0.3, 0.2)
    prev, checked = None, 0
    for k, snap in enumerate(run(sim, 3.0)):
        if k == 50 and model.steering:
            sim.set_steering(np.full(len(model.steering), 0.3))
        rates = np.random.default_rng(k).normal(size=len(model.wheels))
        q = np.asarray(snap.joint_positions, float)
        delta = np.array([q[steer_joint[j]] if j >= 0 else 0.0 for j in steer_of])
        a = np.stack([np.cos(delta), np.sin(delta),
                      xy[:, 0] * np.sin(delta) - xy[:, 1] * np.cos(delta)], axis=1)
        u = rates * np.asarray(model.wheel_radius, float)
        ref = np.linalg.lstsq(a, u, rcond=1e-9)[0]
        assert np.allclose(odo._twist(rates, snap), ref, rtol=1e-12, atol=1e-14 * np.abs(u).max())
        sample = imu.update(snap)
        if sample is not None:
            accel = (np.asarray(snap.base_linear_velocity) -
                     np.asarray(prev.base_linear_velocity)) / (snap.time - prev.time)
            assert np.array_equal(sample.true_linear_acceleration,
                                  specific_force(snap.base_quaternion, accel, engine.GRAVITY))
            checked += 1
        prev = snap
    assert checked > 100
    if model.steering:
        assert np.any(np.abs(delta) > 0.1)          # the fit saw the steered layout
