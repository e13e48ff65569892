# Several states change at once, 15 s a step, after 6 s of still water: the situation
# the study's one-state-at-a-time models never saw. Values in SI (rad, Hz). The follower's
# depth d stays 0: a depth change shifts every sensor's hydrostatic pressure (about
# 147 Pa per 15 mm) and the IMU cannot see it, so only a new tare at the new depth
# would give the study's HPVs (docs/bags.md).
lead_in_s: 6.0
steps:
  - {duration_s: 15.0}                                  # nominal: A 20 deg, f 0.8 Hz
  - {duration_s: 15.0, alpha: 0.3490658503988659, A: 0.4188790204786391,
     beta: -0.17453292519943295}                        # yaw 20, A 24, pitch -10 deg
  - {duration_s: 15.0, alpha: -0.5235987755982988, f: 0.7,
     gamma: 0.3490658503988659}                         # yaw -30 deg, 0.7 Hz, roll 20 deg
  - {duration_s: 15.0, alpha: 0.6981317007977318, A: 0.2792526803190927,
     phi: 0.17453292519943295}                          # yaw 40, A 16, offset 10 deg
  - {duration_s: 15.0, alpha: -0.17453292519943295, f: 0.9, beta: 0.17453292519943295,
     gamma: -0.3490658503988659}                        # yaw -10, 0.9 Hz, pitch 10, roll -20
  - {duration_s: 15.0, A: 0.4886921905584123, phi: -0.17453292519943295}  # A 28, offset -10
