"""The package's ROS 2 nodes: thin rclpy wrappers around the ROS-free core."""
