# Tuning sweep of the fin amplitude A over every study grid value (docs/formation.md,
# "Each gate's threshold"):
# 0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30 deg,
# 10 s a value, after 6 s of still water; the other states nominal. Not a sample bag:
# the gates' thresholds were chosen on recordings of it. Values in SI units.
lead_in_s: 6.0
steps:
  - {duration_s: 10.0, A: 0.0}
  - {duration_s: 10.0, A: 0.03490658503988659}
  - {duration_s: 10.0, A: 0.06981317007977318}
  - {duration_s: 10.0, A: 0.10471975511965978}
  - {duration_s: 10.0, A: 0.13962634015954636}
  - {duration_s: 10.0, A: 0.17453292519943295}
  - {duration_s: 10.0, A: 0.20943951023931956}
  - {duration_s: 10.0, A: 0.24434609527920614}
  - {duration_s: 10.0, A: 0.2792526803190927}
  - {duration_s: 10.0, A: 0.3141592653589793}
  - {duration_s: 10.0, A: 0.3490658503988659}
  - {duration_s: 10.0, A: 0.3839724354387525}
  - {duration_s: 10.0, A: 0.4188790204786391}
  - {duration_s: 10.0, A: 0.4537856055185257}
  - {duration_s: 10.0, A: 0.4886921905584123}
  - {duration_s: 10.0, A: 0.5235987755982988}
