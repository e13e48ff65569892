# Tuning sweep of the tail-beat frequency f over every other study grid value
# (docs/formation.md, "Each gate's threshold"):
# 0.5, 0.6, 0.7, 0.8, 0.9, 1 Hz,
# 10 s a value, after 6 s of still water; the other states nominal. Not a sample bag:
# the gates' thresholds were chosen on recordings of it. Values in SI units.
lead_in_s: 6.0
steps:
  - {duration_s: 10.0, f: 0.5}
  - {duration_s: 10.0, f: 0.6}
  - {duration_s: 10.0, f: 0.7}
  - {duration_s: 10.0, f: 0.8}
  - {duration_s: 10.0, f: 0.9}
  - {duration_s: 10.0, f: 1.0}
