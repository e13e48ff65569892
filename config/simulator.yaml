# Flume simulator constants (lateral_line_estimator.sim.SimConfig), every one with its
# default. SI units. Pass a copy with any subset of keys to
#   lateral-line simulate --config FILE   or   virtual_stm32 --config FILE (if supported)
# Unknown keys are an error. docs/simulator.md explains each constant and its source.
# The noise levels are the sensors' specification, not tuning knobs.

# --- flume and water ---
flow_speed_mps: 0.175            # m/s, the study's flume speed (at fin height)
water_density_kgpm3: 998.0       # kg/m^3, fresh water at 20 C
gravity_mps2: 9.80665            # m/s^2, standard gravity
atmospheric_pressure_pa: 101325.0  # Pa, standard atmosphere (the MS5803 reads absolute)
water_temperature_c: 20.0        # deg C, lab water
water_depth_m: 0.4               # m, flume water depth (assumed; not published)
fin_height_above_bed_m: 0.2      # m, fin mid-span above the bed (mid-depth; assumed)
profile_exponent: 0.14285714285714285  # 1/7 power-law profile of turbulent open channels

# --- fin (stands in for the leader's caudal fin) ---
fin_chord_m: 0.08                # m, pivot to trailing edge (SIMULATOR.md)
fin_span_m: 0.1                  # m, vertical span centred on the fin's mid-height
nose_gap_m: 0.1                  # m, trailing edge at rest to the follower's nose

# --- wake: reverse Karman street ---
circulation_coefficient: 1.5707963267948966  # pi/2: quasi-steady thin aerofoil, Gamma = k c A V
heave_velocity_factor: 0.75      # V = sqrt(U^2 + (0.75 c omega)^2), the 3/4-chord point
core_radius_m: 0.02              # m, Lamb-Oseen core at shedding (about a quarter chord)
eddy_viscosity_m2ps: 5.0e-05     # m^2/s, core growth r^2 = r0^2 + 4 nu_t age (turbulent)
street_deflection_ratio: 0.5     # street axis angle per radian of fin offset phi
shielding_length_m: 0.2          # m, vortex strength e-folds over this past the body front
wake_length_m: 1.2               # m, vortices beyond this flume x are dropped

# --- wake: time-mean thrust jet (sim/jet.py; docs/simulator.md "The mean jet") ---
jet_velocity_ratio: 1.0          # centreline excess at the trailing edge / its peak lateral speed 2 pi f c sin A
jet_decay_wavelengths: 2.0       # e-folding of the excess along the street axis, in street wavelengths U_c/f (0.5 m at nominal)
jet_vertical_sigma_m: 0.02       # m, vertical Gaussian width: a fifth of the 0.1 m span (tip vortices pull the wake to mid-span)
jet_centre_height_m: -0.01       # m, jet centre below the fin's mid-span: the holding rod's wake sits on its upper half
head_mixing_length_m: 0.1        # m, skin distance over which a surface streamline from the nose mixes away the jet's total head

# --- body flow ---
separation_onset_rad: 0.2617993877991494     # 15 deg cross-flow: lee side starts to separate
separation_full_rad: 0.6981317007977318      # 40 deg cross-flow: lee side fully separated
separated_pressure_coefficient: -0.6         # base Cp of separated bluff-body flow
lee_full_cosine: 0.5             # normal within 60 deg of the cross-flow: fully on the lee side
lee_onset_cosine: -0.17          # separation starts 80 deg from the windward stagnation line (cos 100 deg), so a broadside body's ends separate

# --- MS5803-01BA pressure sensors ---
osr: 0                           # 0 = finest OSR whose 2 conversions fit one period (4096 at 50 Hz)
pressure_quantum_pa: 1.0         # Pa, output resolution 0.01 mbar
sensor_offset_pa: 2.0            # Pa RMS, per-sensor offset after zeroing
drift_pa_per_sqrt_min: 1.0       # Pa RMS after one minute, random-walk drift
temperature_offset_c: 0.3        # deg C RMS, per-sensor temperature offset
temperature_noise_c: 0.01        # deg C RMS, temperature resolution
turbulence_rms_pa: 0.7           # Pa RMS, flume turbulence pressure (flow on only)
turbulence_cutoff_hz: 5.0        # Hz, turbulence is low-pass below this
turbulence_correlation_m: 0.06   # m, spatial correlation length between sensors

# --- IMU (MPU-6050 class) ---
accel_noise_density: 0.00392266  # m/s^2/sqrt(Hz) (400 ug/sqrt(Hz))
accel_bias_mps2: 0.02            # m/s^2 RMS per axis, turn-on bias
gyro_noise_density: 8.726646259971648e-05    # rad/s/sqrt(Hz) (0.005 deg/s/sqrt(Hz))
gyro_bias_radps: 0.0017453292519943296       # rad/s RMS per axis (0.1 deg/s), turn-on bias

# --- body and sensors (lateral_line_estimator.geometry.BodyGeometry) ---
geometry:
  semi_axes_m: [0.2, 0.0705, 0.066]          # m, ellipsoid half-length, half-width, half-height
  flank_stations_m: [0.15, 0.08, 0.0, -0.08] # m, body x of PL1..PL4 / PR1..PR4
  flank_height_m: 0.0                        # m, body z of the flank rows (mid-height)
  pivot_x_m: 0.1                             # m, body x of the vertical holding rod the follower turns about (a quarter length ahead of its centre; docs/simulator.md "The holding rod")
