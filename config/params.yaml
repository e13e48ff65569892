# Default parameters of the lateral_line_estimator nodes (ros2 run / ros2 launch).
# Every parameter a node declares has its default here; units are in the names.
/**/serial_driver:
  ros__parameters:
    port: /dev/ttyACM0                # serial device of the STM32 board (a symlink is fine)
    baud_rate: 921600                 # bit/s; ignored by USB CDC and pseudo-terminals
    frame_format: binary              # binary | csv (docs/protocol.md)
    frame_id_prefix: lateral_line/    # pressure frame ids: prefix + p0, pl1, ..., pr4
    imu_frame_id: lateral_line/imu
    timestamp_mode: smoothed          # smoothed (receive time de-jittered by the MCU clock) | receive
    max_clock_drift_ppm: 100.0        # MCU clock drift the smoothed stamps follow
    reconnect_period_s: 1.0           # retry period while the port is missing
    # Per-sensor variance, Pa^2, order P0, PL1..PL4, PR1..PR4: MS5803-01BA at OSR 4096.
    pressure_variance_pa2: [1.44, 1.44, 1.44, 1.44, 1.44, 1.44, 1.44, 1.44, 1.44]
    stuck_frames: 25                  # identical consecutive readings that mark a sensor stuck
    diagnostics_period_s: 1.0
/**/estimator:
  ros__parameters: {}
