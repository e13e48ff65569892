# Fin amplitude A from 0 to 30 deg in 6 deg steps (study grid values), 10 s a value,
# after 6 s of still water; the other states nominal (f 0.8 Hz, alpha 0). Values in rad.
lead_in_s: 6.0
steps:
  - {duration_s: 10.0, A: 0.0}
  - {duration_s: 10.0, A: 0.10471975511965978}  # 6 deg
  - {duration_s: 10.0, A: 0.20943951023931956}  # 12 deg
  - {duration_s: 10.0, A: 0.3141592653589793}   # 18 deg
  - {duration_s: 10.0, A: 0.4188790204786391}   # 24 deg
  - {duration_s: 10.0, A: 0.5235987755982988}   # 30 deg
