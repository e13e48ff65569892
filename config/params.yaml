# Default parameters of the lateral_line_estimator nodes (ros2 run / ros2 launch).
# Every parameter a node declares has its default here; units are in the names.
/**/serial_driver:
  ros__parameters: {}
/**/estimator:
  ros__parameters: {}
