# Parameters of the terrasim simulator node (node name `terrasim`).
# Use: ros2 run terrasim_ros simulator --ros-args --params-file config/simulator.yaml
#  or: ros2 launch terrasim_ros simulator.launch.py params_file:=<this file>
# Units: SI (m, rad, s, Hz).  Arrays of doubles must be written with a
# decimal point (0.0, not 0).  Read-only parameters can only be set here or
# on the command line; see docs/node.md for every parameter.
terrasim:
  ros__parameters:
    rover: el_dorado_ii          # config/rovers/<name>.yaml or a path (read-only)
    soil: toyoura_flat           # config/soils/<name>.yaml or a path (read-only)
    terrain: "random:0"          # flat | slope:<deg> | random:<seed> | DEM path (read-only)
    initial_pose: [0.0, 0.0, 0.0]  # x m, y m, yaw rad (height from the terrain)
    # physics_rate: 1000.0       # Hz, 50-10000 (read-only); default 1 / terrasim_ros.core.engine.DEFAULT_DT
    publish_rate: 50.0           # Hz (a whole number of physics steps per publication)
    real_time_factor: 1.0        # 0 = as fast as possible
    cmd_timeout: 0.5             # s of simulated time; 0 = never time out
    cmd_vel_stamped: false       # true: cmd_vel is geometry_msgs/TwistStamped (read-only)
    odom_frame: odom             # (read-only)
    base_frame: base_link        # (read-only)
    record: false                # record a rosbag2 MCAP bag
    record_dir: bags             # new bags go into <record_dir>/terrasim_<date>_<time>
    auto_reset: false            # true: after a simulation error reset to initial_pose, go on
