# Tuning sweep of the relative roll gamma over every other study grid value
# (docs/formation.md, "Each gate's threshold"):
# -50, -30, -10, 10, 30, 50 deg,
# 10 s a value, after 6 s of still water; the other states nominal. Not a sample bag:
# the gates' thresholds were chosen on recordings of it. Values in SI units.
lead_in_s: 6.0
steps:
  - {duration_s: 10.0, gamma: -0.8726646259971648}
  - {duration_s: 10.0, gamma: -0.5235987755982988}
  - {duration_s: 10.0, gamma: -0.17453292519943295}
  - {duration_s: 10.0, gamma: 0.17453292519943295}
  - {duration_s: 10.0, gamma: 0.5235987755982988}
  - {duration_s: 10.0, gamma: 0.8726646259971648}
