# The demo's flume session (lateral-line demo): relative yaw, then the leader's
# tail-beat amplitude, changed one at a time from the nominal state, about a minute.
# SI units: alpha and A in rad (deg in the comments). Format: lateral_line_estimator/sim/schedule.py.
lead_in_s: 8.0            # still water: the tare (the shipped bundle: 250 frames, 5 s) happens here
steps:
  - {duration_s: 10.0}                    # nominal: alpha 0, A 20 deg
  - {duration_s: 10.0, alpha: 0.3491}     # yaw +20 deg
  - {duration_s: 10.0, alpha: -0.3491}    # yaw -20 deg
  - {duration_s: 10.0, alpha: 0.6981}     # yaw +40 deg
  - {duration_s: 10.0, A: 0.1745}         # amplitude 10 deg
  - {duration_s: 10.0, A: 0.4887}         # amplitude 28 deg
