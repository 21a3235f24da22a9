"""Launch the terrasim simulator node.

    ros2 launch terrasim_ros simulator.launch.py [params_file:=<yaml>] \
        [use_sim_time:=false] [namespace:=<ns>] [terrain:=random:0] [record:=false]

``params_file`` defaults to the package's config/simulator.yaml; the other
arguments override single parameters.  Needs the ``launch`` and
``launch_ros`` packages (any ROS 2 install); the PyPI wheels in this
repository's .venv do not have them - run ``simulator`` directly there.
"""
import os

try:
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node
    from launch_ros.parameter_descriptions import ParameterValue
except ImportError as exc:  # the PyPI wheels have no launch/launch_ros
    raise ImportError(
        f'simulator.launch.py needs the ROS 2 packages launch and launch_ros ({exc}); '
        'without them start the node directly: simulator --ros-args --params-file '
        'config/simulator.yaml') from exc


def _default_params_file():
    try:
        from ament_index_python.packages import get_package_share_directory
        share = get_package_share_directory('terrasim_ros')
    except (ImportError, LookupError, OSError, ValueError):
        share = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
    return os.path.join(share, 'config', 'simulator.yaml')


def generate_launch_description():
    args = [
        DeclareLaunchArgument('params_file', default_value=_default_params_file(),
                              description='Parameters file of the terrasim node'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace of the node and its topics'),
        DeclareLaunchArgument('terrain', default_value='random:0',
                              description="'flat', 'slope:<deg>', 'random:<seed>' or a DEM path"),
        DeclareLaunchArgument('record', default_value='false',
                              description='Record a rosbag2 MCAP bag'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='Stamp the node\'s own clock with /clock (the '
                                          'simulator publishes /clock either way)'),
    ]
    node = Node(
        package='terrasim_ros',
        executable='simulator',
        name='terrasim',
        namespace=LaunchConfiguration('namespace'),
        output='screen',
        emulate_tty=True,
        parameters=[LaunchConfiguration('params_file'),
                    {'terrain': ParameterValue(LaunchConfiguration('terrain'), value_type=str),
                     'record': ParameterValue(LaunchConfiguration('record'), value_type=bool),
                     'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                                    value_type=bool)}],
    )
    return LaunchDescription(args + [node])
