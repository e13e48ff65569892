# Tuning sweep of the relative yaw alpha over every study grid value (docs/formation.md,
# "Each gate's threshold"):
# -90, -80, -70, -60, -50, -40, -30, -20, -10, 0, 10, 20, 30, 40, 50, 60, 70, 80, 90 deg,
# 10 s a value, after 6 s of still water; the other states nominal. Not a sample bag:
# the gates' thresholds were chosen on recordings of it. Values in SI units.
lead_in_s: 6.0
steps:
  - {duration_s: 10.0, alpha: -1.5707963267948966}
  - {duration_s: 10.0, alpha: -1.3962634015954636}
  - {duration_s: 10.0, alpha: -1.2217304763960306}
  - {duration_s: 10.0, alpha: -1.0471975511965976}
  - {duration_s: 10.0, alpha: -0.8726646259971648}
  - {duration_s: 10.0, alpha: -0.6981317007977318}
  - {duration_s: 10.0, alpha: -0.5235987755982988}
  - {duration_s: 10.0, alpha: -0.3490658503988659}
  - {duration_s: 10.0, alpha: -0.17453292519943295}
  - {duration_s: 10.0, alpha: 0.0}
  - {duration_s: 10.0, alpha: 0.17453292519943295}
  - {duration_s: 10.0, alpha: 0.3490658503988659}
  - {duration_s: 10.0, alpha: 0.5235987755982988}
  - {duration_s: 10.0, alpha: 0.6981317007977318}
  - {duration_s: 10.0, alpha: 0.8726646259971648}
  - {duration_s: 10.0, alpha: 1.0471975511965976}
  - {duration_s: 10.0, alpha: 1.2217304763960306}
  - {duration_s: 10.0, alpha: 1.3962634015954636}
  - {duration_s: 10.0, alpha: 1.5707963267948966}
