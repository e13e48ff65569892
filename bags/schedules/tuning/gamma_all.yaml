# Tuning sweep of the relative roll gamma over every study grid value (docs/formation.md,
# "Each gate's threshold"):
# -50, -40, -30, -20, -10, 0, 10, 20, 30, 40, 50 deg,
# 10 s a value, after 6 s of still water; the other states nominal. Not a sample bag:
# the gates' thresholds were chosen on recordings of it. Values in SI units.
lead_in_s: 6.0
steps:
  - {duration_s: 10.0, gamma: -0.8726646259971648}
  - {duration_s: 10.0, gamma: -0.6981317007977318}
  - {duration_s: 10.0, gamma: -0.5235987755982988}
  - {duration_s: 10.0, gamma: -0.3490658503988659}
  - {duration_s: 10.0, gamma: -0.17453292519943295}
  - {duration_s: 10.0, gamma: 0.0}
  - {duration_s: 10.0, gamma: 0.17453292519943295}
  - {duration_s: 10.0, gamma: 0.3490658503988659}
  - {duration_s: 10.0, gamma: 0.5235987755982988}
  - {duration_s: 10.0, gamma: 0.6981317007977318}
  - {duration_s: 10.0, gamma: 0.8726646259971648}
