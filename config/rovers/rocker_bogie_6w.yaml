# rocker_bogie_6w: MER-class 6-wheel rocker-bogie rover (sources and which
# numbers are estimated: see the header of rocker_bogie_6w.urdf).
# Units: m, kg, N m, rad, rad/s.
name: rocker_bogie_6w
urdf: rocker_bogie_6w.urdf
drive: explicit_steering

# Differential between the rockers (MER has one across the body):
# q_rocker_right = -q_rocker_left.
couplings:
  - {joint: rocker_right_joint, follows: rocker_left_joint, ratio: -1.0}

# Wheel terramechanics geometry: radius 0.13 m (26 cm diameter, cited);
# width, lugs (MER wheels have cleats) and r_s, R_i estimated.
# Motors (estimated): top speed 5 cm/s (cited) = 0.38 rad/s at r = 0.13 m,
# max_speed allows 1.0 rad/s; max_torque 60 N m per wheel (estimated).
wheel_defaults: &wheel
  radius: 0.13
  width: 0.16
  lug_height: 0.007
  lug_count: 31
  shearing_radius: 0.1335
  deformation_radius: 0.1335
  max_torque: 60.0
  max_speed: 1.0
  kp: 40.0
  ki: 200.0

wheels:
  - {<<: *wheel, name: front_left, link: front_left_wheel_link, joint: front_left_wheel_joint}
  - {<<: *wheel, name: front_right, link: front_right_wheel_link, joint: front_right_wheel_joint}
  - {<<: *wheel, name: middle_left, link: middle_left_wheel_link, joint: middle_left_wheel_joint}
  - {<<: *wheel, name: middle_right, link: middle_right_wheel_link, joint: middle_right_wheel_joint}
  - {<<: *wheel, name: rear_left, link: rear_left_wheel_link, joint: rear_left_wheel_joint}
  - {<<: *wheel, name: rear_right, link: rear_right_wheel_link, joint: rear_right_wheel_joint}

# Steering (estimated): +-1.5 rad, 0.5 rad/s, PD gains, 40 N m.
steer_defaults: &steer
  lower: -1.5
  upper: 1.5
  max_rate: 0.5
  kp: 200.0
  kd: 20.0
  max_torque: 40.0

steering:
  - {<<: *steer, name: front_left_steer, joint: front_left_steer_joint}
  - {<<: *steer, name: front_right_steer, joint: front_right_steer_joint}
  - {<<: *steer, name: rear_left_steer, joint: rear_left_steer_joint}
  - {<<: *steer, name: rear_right_steer, joint: rear_right_steer_joint}

# Body-twist command limits (set_body_twist, cmd_vel), as diff_drive_controller's
# linear.x.* / angular.z.* (estimated: MER-class drives accelerate gently;
# max_velocity = max_speed r_s).  Raw wheel arrays bypass them.
command_limits:
  linear:  {max_velocity: 0.13, max_acceleration: 0.25, max_deceleration: 0.25, max_jerk: 2.5}  # m/s, m/s^2, m/s^3
  angular: {max_velocity: 0.5, max_acceleration: 0.5, max_deceleration: 0.5, max_jerk: 5.0}     # rad/s, rad/s^2, rad/s^3
# Simulated sensors (core/sensors.py; topics imu and wheel_odom).  The IMU sits
# at the base_link origin.  Values: the parts' data sheets, typical values.
sensors:
  imu:
    part: Bosch Sensortec BMI088 (data sheet BST-BMI088-DS001, typical values)
    rate: 50.0                     # Hz (at most the publish rate)
    accel_noise_density: 1.716e-3  # (m/s^2)/sqrt(Hz) = 175 ug/sqrt(Hz)
    accel_bias: 0.196              # m/s^2, 1-sigma turn-on offset = 20 mg
    gyro_noise_density: 2.443e-4   # (rad/s)/sqrt(Hz) = 0.014 deg/s/sqrt(Hz)
    gyro_bias: 0.01745             # rad/s, 1-sigma zero-rate offset = 1 deg/s
    seed: 0
  wheel_encoders:
    part: US Digital E5 optical encoder, 1024 CPR (4096 quadrature counts per turn)
    counts_per_revolution: 4096
    rate: 50.0                     # Hz
    slip_std: 0.1                  # assumed: speed error / speed on loose sand
    skid_std: 0.3                  # assumed: yaw-rate error / yaw rate (skid)
