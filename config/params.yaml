# Default parameters of the lateral_line_estimator nodes (ros2 run / ros2 launch).
# Every parameter a node declares has its default here; units are in the names.
/**/serial_driver:
  ros__parameters:
    port: /dev/ttyACM0                # serial device of the STM32 board (a symlink is fine)
    baud_rate: 921600                 # bit/s; ignored by USB CDC and pseudo-terminals
    frame_format: binary              # binary | csv (docs/protocol.md)
    frame_id_prefix: lateral_line/    # frame ids: prefix + p0, pl1, ..., pr4; whole frame: prefix + array
    imu_frame_id: lateral_line/imu
    timestamp_mode: smoothed          # smoothed (receive time de-jittered by the MCU clock) | receive
    max_clock_drift_ppm: 100.0        # MCU clock drift the smoothed stamps follow
    reconnect_period_s: 1.0           # retry period while the port is missing
    # Per-sensor variance, Pa^2, order P0, PL1..PL4, PR1..PR4: MS5803-01BA at OSR 4096.
    pressure_variance_pa2: [1.44, 1.44, 1.44, 1.44, 1.44, 1.44, 1.44, 1.44, 1.44]
    stuck_frames: 25                  # identical consecutive readings that mark a sensor stuck
    diagnostics_period_s: 1.0
/**/estimator:
  ros__parameters:
    models_dir: ''                    # model bundle directory; '' = the installed models/
    states: []                        # states to estimate, e.g. [alpha, f]; [] = all in the bundle
    aggregation: median               # none | median | mean of the last aggregation_samples predictions
    aggregation_samples: 25           # K predictions aggregated (25 = 0.5 s at 50 Hz)
    publish_rate_hz: 0.0              # 0 = publish every frame; else a fixed rate
    frame_id: base_link               # frame of relative_pose: the follower's body (REP-103)
    tare_samples: 0                   # still-water samples averaged by a tare; 0 = the bundle's
    hydrostatic_compensation: true    # correct pressures for posture changes from the IMU gravity direction
    smoothing_sigma_s: 0.0            # 0 = the bundle's smoothing (any other value must equal it)
    smoothing_width_sigmas: 3.0       # checked against the bundle only when smoothing_sigma_s > 0
    range_margin: 0.5                 # fraction of a feature's training span tolerated outside it
    max_gap_s: 0.5                    # a longer pause between frames restarts the feature windows
    sync_timeout_s: 0.1               # wait for a frame's missing messages
    sync_hold_frames: 5               # frames a lost sensor reading is held before it counts as missing
    diagnostics_period_s: 1.0
    input_topics: frame               # frame: the driver's lateral_line/frame | sensors: per-sensor topics (older bags)
/**/bag_replay:
  ros__parameters:
    bag: ''                           # bag directory or file to replay (required)
    rate: 1.0                         # speed factor on the recorded timing; 0.0 = as fast as possible
    loop: false                       # start again at the end of the bag
    topics: []                        # topics to publish (relative or absolute); [] = all
    namespace: ''                     # namespace the sensor topics were recorded under; '' = found, '/' = root
    start_delay_s: 1.0                # wait before the first message, for subscribers to match
/**/ground_truth:
  ros__parameters:
    # A flume rig's set points (docs/datasets.md), SI units; change them as the rig moves.
    d: 0.0                            # m, leader above the follower
    A: 0.3490658503988659             # rad, tail-beat amplitude (20 deg)
    f: 0.8                            # Hz, tail-beat frequency
    phi: 0.0                          # rad, tail-beat offset
    alpha: 0.0                        # rad, relative yaw
    beta: 0.0                         # rad, relative pitch
    gamma: 0.0                        # rad, relative roll
    flow_on: false                    # the flow runs; false during the still-water lead-in
    publish_period_s: 0.5             # publish again this often, besides on every change
