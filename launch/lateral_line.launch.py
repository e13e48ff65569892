"""
Start the serial driver and the estimator of one follower, with config/params.yaml.

Usage:
    ros2 launch lateral_line_estimator lateral_line.launch.py namespace:=follower1
    # replaying a bag into the estimator alone, on the bag's clock (docs/bags.md):
    ros2 launch lateral_line_estimator lateral_line.launch.py driver:=false use_sim_time:=true

Arguments: ``namespace`` (''), ``params_file`` (the installed config/params.yaml),
``use_sim_time`` (false: true takes the time from /clock, e.g. ``ros2 bag play --clock``),
``log_level`` (info), ``driver`` (true: false starts the estimator only) and
``input_topics``, the estimator's input: ``frame`` (the driver's whole-frame topic) with
the driver, ``sensors`` (the per-sensor topics every bag holds) without it.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description():
    """Return the driver (unless driver:=false) and estimator nodes in the namespace."""
    share = get_package_share_directory('lateral_line_estimator')
    namespace = LaunchConfiguration('namespace')
    params = LaunchConfiguration('params_file')
    use_sim_time = LaunchConfiguration('use_sim_time')
    log_level = LaunchConfiguration('log_level')
    driver = LaunchConfiguration('driver')
    input_topics = LaunchConfiguration('input_topics')
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='ROS namespace of this follower robot'),
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(share, 'config', 'params.yaml'),
                              description='YAML file with the node parameters'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='take the time from /clock (bag replay with --clock)'),
        DeclareLaunchArgument('log_level', default_value='info',
                              description='log level of both nodes: debug, info, warn, error'),
        DeclareLaunchArgument('driver', default_value='true',
                              description='start serial_driver; false for bag replay'),
        # Bags hold the per-sensor topics; the driver also publishes the whole frame.
        DeclareLaunchArgument('input_topics',
                              default_value=PythonExpression(
                                  ["'frame' if '", driver, "'.lower() == 'true' else 'sensors'"]),
                              description="estimator input: 'frame' (default with the driver) "
                                          "or 'sensors' (default without: bag replay)"),
        Node(package='lateral_line_estimator', executable='serial_driver',
             name='serial_driver', namespace=namespace,
             parameters=[params, {'use_sim_time': use_sim_time}],
             ros_arguments=['--log-level', log_level], output='screen',
             condition=IfCondition(driver)),
        Node(package='lateral_line_estimator', executable='estimator',
             name='estimator', namespace=namespace,
             parameters=[params, {'use_sim_time': use_sim_time, 'input_topics': input_topics}],
             ros_arguments=['--log-level', log_level], output='screen'),
    ])
