# Relative yaw alpha through every second value of the study's grid, -60 to 60 deg,
# 10 s a value, after 6 s of still water; the other states nominal (A 20 deg, f 0.8 Hz).
# Values in rad (SI). Recorded by: bags/README.md
lead_in_s: 6.0
steps:
  - {duration_s: 10.0, alpha: -1.0471975511965976}  # -60 deg
  - {duration_s: 10.0, alpha: -0.6981317007977318}  # -40 deg
  - {duration_s: 10.0, alpha: -0.3490658503988659}  # -20 deg
  - {duration_s: 10.0, alpha: 0.0}
  - {duration_s: 10.0, alpha: 0.3490658503988659}   # 20 deg
  - {duration_s: 10.0, alpha: 0.6981317007977318}   # 40 deg
  - {duration_s: 10.0, alpha: 1.0471975511965976}   # 60 deg
