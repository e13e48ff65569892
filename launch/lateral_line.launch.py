"""
Start the serial driver and the estimator of one follower, with config/params.yaml.

Usage: ros2 launch lateral_line_estimator lateral_line.launch.py namespace:=follower1
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Return the driver and estimator nodes in the chosen namespace."""
    share = get_package_share_directory('lateral_line_estimator')
    namespace = LaunchConfiguration('namespace')
    params = LaunchConfiguration('params_file')
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='ROS namespace of this follower robot'),
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(share, 'config', 'params.yaml'),
                              description='YAML file with the node parameters'),
        Node(package='lateral_line_estimator', executable='serial_driver',
             name='serial_driver', namespace=namespace, parameters=[params], output='screen'),
        Node(package='lateral_line_estimator', executable='estimator',
             name='estimator', namespace=namespace, parameters=[params], output='screen'),
    ])
