<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>terrasim_ros</name>
  <version>0.1.0</version>
  <description>
    Terramechanics-based simulator of wheeled rovers on deformable rough terrain
    (Ding et al. 2010): floating-base recursive multibody dynamics, wheel-soil
    forces, DEM terrain, a ROS 2 simulator node and rosbag2 MCAP recording.
  </description>
  <maintainer email="terrasim@example.com">terrasim_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>simulation_interfaces</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- terrasim analyze: rosbag2 reading (rosbags, pip) and Parquet tables (pyarrow) -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-pyarrow</exec_depend>
  <!-- recording (rosbag2 MCAP writer/reader), DEM files, progress bars -->
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-tifffile</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <!-- terrasim sweep: Dask cluster execution, Parquet table, Dask dashboard -->
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-bokeh</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>pinocchio</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
