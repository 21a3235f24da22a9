# El-Dorado II (Ding et al., ICRA 2010): what the URDF cannot say.
# ASSUMED MODEL: the paper gives no masses, dimensions, motor data or
# controller gains; every number below is an assumption (plausible for a
# small 4-wheel skid-steered test rover).  Units: m, kg, N m, rad, rad/s.
name: el_dorado_ii
urdf: el_dorado_ii.urdf
drive: skid_steer

# Differential between the two rockers: q_right = ratio * q_left (paper: q1 = -q2).
couplings:
  - {joint: rocker_right_joint, follows: rocker_left_joint, ratio: -1.0}

# Wheel numbering (assumed): wheel_1 front left, wheel_2 front right,
# wheel_3 rear left, wheel_4 rear right (the paper's "wheel 4").
# Terramechanics geometry (all assumed): radius r, width b, lug height h,
# lug count, shearing radius r_s and deformation radius R_i (both in [r, r+h]).
# Motor (assumed): max_torque N m, max_speed rad/s at the wheel; wheel-speed
# PI gains kp (N m s/rad), ki (N m/rad).
wheel_defaults: &wheel
  radius: 0.09            # assumed
  width: 0.11             # assumed
  lug_height: 0.010       # assumed (10 mm lugs)
  lug_count: 24           # assumed
  shearing_radius: 0.100  # assumed (r + h: the lug tips shear the soil).  With r + h/2 and
                          # 5 mm lugs (old values) the model's peak DP/W on toyoura_slope is
                          # 0.245 < tan 15 deg: the paper's 15 deg climb would be impossible;
                          # now 0.314 (s ~ 0.6).  Side effect: DP = +0.01 W at zero slip, so a
                          # free-rolling wheel runs at a slightly negative slip.  See
                          # docs/validation.md.
  deformation_radius: 0.100   # assumed (r + h)
  max_torque: 10.0        # assumed
  max_speed: 6.0          # assumed (0.54 m/s at r = 0.09 m)
  kp: 2.0                 # assumed
  ki: 10.0                # assumed

wheels:
  - {<<: *wheel, name: wheel_1, link: wheel_1_link, joint: wheel_1_joint}   # front left
  - {<<: *wheel, name: wheel_2, link: wheel_2_link, joint: wheel_2_joint}   # front right
  - {<<: *wheel, name: wheel_3, link: wheel_3_link, joint: wheel_3_joint}   # rear left
  - {<<: *wheel, name: wheel_4, link: wheel_4_link, joint: wheel_4_joint}   # rear right (paper's wheel 4)

steering: []

# Body-twist command limits (set_body_twist, cmd_vel), as diff_drive_controller's
# linear.x.* / angular.z.* (assumed: gentle for a 30 kg rover on sand; a stop
# from 0.25 m/s takes 0.5 s and ~6 cm).  Raw wheel arrays bypass them.
command_limits:
  linear:  {max_velocity: 0.6, max_acceleration: 0.5, max_deceleration: 0.5, max_jerk: 5.0}   # m/s, m/s^2, m/s^3
  angular: {max_velocity: 2.0, max_acceleration: 1.5, max_deceleration: 1.5, max_jerk: 15.0}  # rad/s, rad/s^2, rad/s^3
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
