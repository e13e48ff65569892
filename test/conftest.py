"""Test-wide settings: DDS discovery never leaves this host."""

import os

# Set before any test imports rclpy; .ci/run and tools/dev.sh set them too.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', '57')
