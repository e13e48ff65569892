# Tuning sweep of the relative pitch beta over every other study grid value
# (docs/formation.md, "Each gate's threshold"):
# -20, -10, 0, 10, 20 deg,
# 10 s a value, after 6 s of still water; the other states nominal. Not a sample bag:
# the gates' thresholds were chosen on recordings of it. Values in SI units.
lead_in_s: 6.0
steps:
  - {duration_s: 10.0, beta: -0.3490658503988659}
  - {duration_s: 10.0, beta: -0.17453292519943295}
  - {duration_s: 10.0, beta: 0.0}
  - {duration_s: 10.0, beta: 0.17453292519943295}
  - {duration_s: 10.0, beta: 0.3490658503988659}
