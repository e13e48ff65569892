"""The simulator shows the trends SIMULATOR.md asks of its physics."""

import math

from lateral_line_estimator.layout import NOMINAL, SENSORS
from lateral_line_estimator.sim import FlumeSimulator, SimConfig
import numpy as np
import pytest

RATE_HZ = 50.0
LEFT = [SENSORS.index(name) for name in ('PL1', 'PL2', 'PL3', 'PL4')]
RIGHT = [SENSORS.index(name) for name in ('PR1', 'PR2', 'PR3', 'PR4')]
P0 = SENSORS.index('P0')


def flow_run(state, samples=1000, warmup=250, seed=3, config=SimConfig()):
    """Return the noise-free flow pressure (samples, 9) after the wake has established."""
    simulator = FlumeSimulator(config, RATE_HZ, seed)
    simulator.advance(25, state, flow_on=False)
    simulator.advance(warmup, state)
    return simulator.advance(samples, state).flow_pa


def oscillation(state, **kwargs):
    """Return the RMS (Pa) of each sensor's flow-pressure oscillation."""
    return flow_run(state, **kwargs).std(axis=0)


def mean_shift_range(name, values):
    """Return per sensor the range (Pa) of the mean flow pressure over ``values``."""
    means = np.array([flow_run(NOMINAL.replace(**{name: v})).mean(axis=0) for v in values])
    return means.max(axis=0) - means.min(axis=0)


def test_no_oscillation_without_amplitude_and_growth_with_amplitude():
    amplitudes = [math.radians(a) for a in (0, 10, 20, 30)]
    rms = np.array([oscillation(NOMINAL.replace(A=a)) for a in amplitudes])
    assert np.all(rms[0] < 1e-9), 'A = 0 sheds no vortices: the pressure must be steady'
    for sensor in (P0, LEFT[0], RIGHT[0]):
        assert np.all(np.diff(rms[:, sensor]) > 0), (sensor, rms[:, sensor])


def test_oscillation_grows_with_frequency():
    rms = np.array([oscillation(NOMINAL.replace(f=f)) for f in (0.5, 0.75, 1.0)])
    for sensor in (P0, LEFT[0], RIGHT[0]):
        assert np.all(np.diff(rms[:, sensor]) > 0), (sensor, rms[:, sensor])


@pytest.mark.parametrize('frequency', [0.5, 0.8, 1.0])
def test_pressure_oscillates_at_the_shedding_frequency(frequency):
    flow = flow_run(NOMINAL.replace(f=frequency), samples=2000)
    spectrum = np.abs(np.fft.rfft(flow - flow.mean(axis=0), axis=0))
    frequencies = np.fft.rfftfreq(len(flow), 1.0 / RATE_HZ)
    peak_hz = frequencies[spectrum.argmax(axis=0)]
    resolution = RATE_HZ / len(flow)
    # The nose feels both rows: 2f. A front flank feels its own row's vortices once per
    # cycle (f), and, in the mean jet's faster stream, both rows' streamwise velocity
    # (2f): the f line stays at least half the strongest.
    assert abs(peak_hz[P0] - 2 * frequency) <= resolution
    at_f = np.argmin(np.abs(frequencies - frequency))
    for sensor in (LEFT[0], RIGHT[0]):
        assert spectrum[at_f, sensor] >= 0.5 * spectrum[:, sensor].max(), sensor
        assert abs(peak_hz[sensor] - frequency) <= resolution or abs(
            peak_hz[sensor] - 2 * frequency) <= resolution


def test_nose_stagnation_pressure_without_wake():
    flow = flow_run(NOMINAL.replace(A=0.0), samples=50)
    config = SimConfig()
    stagnation = 0.5 * config.water_density_kgpm3 * config.flow_speed_mps ** 2
    assert stagnation == pytest.approx(15.28, abs=0.01)
    assert flow[:, P0] == pytest.approx(stagnation, abs=0.05)


@pytest.mark.parametrize('name, values', [
    ('alpha', np.radians([-60, -30, 0, 30, 60])),
    ('beta', np.radians([-20, -10, 0, 10, 20])),
    ('A', np.radians([0, 10, 20, 30])),
    ('phi', np.radians([-30, -15, 0, 15, 30])),
])
def test_nose_shows_the_largest_mean_shift(name, values):
    shifts = mean_shift_range(name, values)
    assert shifts.argmax() == P0, dict(zip(SENSORS, shifts.round(2)))


def test_wake_sensitivity_falls_from_front_to_back():
    rms = oscillation(NOMINAL)
    assert np.all(np.diff(rms[LEFT]) < 0), rms[LEFT]
    assert np.all(np.diff(rms[RIGHT]) < 0), rms[RIGHT]
    shifts = mean_shift_range('phi', np.radians([-30, -15, 0, 15, 30]))
    assert np.all(np.diff(shifts[LEFT]) < 0), shifts[LEFT]
    assert np.all(np.diff(shifts[RIGHT]) < 0), shifts[RIGHT]


def test_yaw_moves_the_front_flanks_more_than_the_rear():
    # The follower turns about its holding rod, ahead of its centre: the front sweeps
    # through the jet and the rear swings wide of it, as in the flume (PL1/PR1 4.5/4.1 Pa
    # of C2 against 1.2 Pa at the rear).
    shifts = mean_shift_range('alpha', np.radians([-60, -30, 0, 30, 60]))
    assert shifts[LEFT[0]] > 1.5 * shifts[LEFT[-1]], shifts.round(1)
    assert shifts[RIGHT[0]] > 1.5 * shifts[RIGHT[-1]], shifts.round(1)


@pytest.mark.parametrize('name, value', [('alpha', math.radians(30)), ('phi', math.radians(15)),
                                         ('alpha', math.radians(70))])
def test_mirror_symmetry_swaps_left_and_right(name, value):
    # At 0.5 Hz half a stroke is 50 samples, so the mirrored wake (the same street half a
    # period later) is sampled at the same phases; 1000 samples are 10 whole periods.
    base = NOMINAL.replace(f=0.5)
    plus = flow_run(base.replace(**{name: value})).mean(axis=0)
    minus = flow_run(base.replace(**{name: -value})).mean(axis=0)
    assert plus[LEFT] == pytest.approx(minus[RIGHT], abs=0.02)
    assert plus[RIGHT] == pytest.approx(minus[LEFT], abs=0.02)
    assert plus[P0] == pytest.approx(minus[P0], abs=0.02)
    assert np.abs(plus[LEFT] - plus[RIGHT]).max() > 0.5, 'the state must break the symmetry'


def test_distance_moves_the_nose_mean_strongly_and_the_flanks_less():
    # The flume study's strongest response: a 15 mm step of d moves the nose's mean HPV
    # by about 11 Pa (range about 36 Pa over the grid), single-peaked, the flanks much
    # less; the fin's mean jet (sim/jet.py) is a few cm high, so the nose leaves it.
    grid = np.arange(-0.045, 0.0451, 0.015)
    means = np.array([flow_run(NOMINAL.replace(d=d), samples=500).mean(axis=0) for d in grid])
    ranges = means.max(axis=0) - means.min(axis=0)
    assert ranges[P0] > 15.0, ranges.round(1)
    assert np.all(ranges[1:] < 0.5 * ranges[P0]), ranges.round(1)
    assert ranges[LEFT[0]] > ranges[LEFT[-1]] and ranges[RIGHT[0]] > ranges[RIGHT[-1]]
    peak = int(means[:, P0].argmax())
    assert 0 < peak < len(grid) - 1, 'the nose is highest inside the grid, in the jet'
    # Top and bottom differ: the jet's centre sits below the fin's mid-span.
    assert abs(means[0, P0] - means[-1, P0]) > 1.0


def test_roll_changes_the_flow_pressure_little_but_the_hydrostatics_a_lot():
    gamma = math.radians(10)
    level = flow_run(NOMINAL).mean(axis=0)
    rolled = flow_run(NOMINAL.replace(gamma=gamma)).mean(axis=0)
    # Rolling lifts one flank row and lowers the other in the jet's vertical profile:
    # about a pascal at 10 deg (the study's flanks respond to roll monotonically).
    assert np.abs(rolled - level).max() < 2.0
    assert abs(rolled[P0] - level[P0]) < 0.1, 'the nose is on the roll axis'
    yawed = flow_run(NOMINAL.replace(alpha=gamma)).mean(axis=0)
    assert np.abs(yawed - level).max() > 3.0

    simulator = FlumeSimulator(seed=5)
    still = simulator.advance(400, NOMINAL.replace(gamma=gamma), flow_on=False)
    config = SimConfig()
    height = 2 * config.geometry.semi_axes_m[1] * math.sin(gamma)
    expected = config.water_density_kgpm3 * config.gravity_mps2 * height
    left, right = SENSORS.index('PL3'), SENSORS.index('PR3')
    measured = (still.pressure_pa[:, right] - still.pressure_pa[:, left]).mean()
    assert expected == pytest.approx(240, abs=5)
    assert measured == pytest.approx(expected, abs=8.0)  # offsets of about 2 Pa each
    assert np.all(still.flow_pa == 0.0)
    assert np.abs(still.hpv_pa.mean(axis=0)).max() < 0.4, 'still-water HPV is noise only'


def test_accelerometer_reads_gravity_of_the_posture():
    beta, gamma = math.radians(15), math.radians(-20)
    simulator = FlumeSimulator(seed=2)
    level = simulator.advance(200, NOMINAL, flow_on=False)
    tilted = simulator.advance(200, NOMINAL.replace(beta=beta, gamma=gamma), flow_on=False)
    g = SimConfig().gravity_mps2
    assert level.accel_mps2.mean(axis=0) == pytest.approx([0, 0, g], abs=0.1)
    expected = g * np.array([-math.sin(beta), math.cos(beta) * math.sin(gamma),
                             math.cos(beta) * math.cos(gamma)])
    assert tilted.accel_mps2.mean(axis=0) == pytest.approx(expected, abs=0.1)
    assert np.abs(tilted.gyro_radps.mean(axis=0)).max() < 0.02
    assert tilted.accel_mps2.std(axis=0).min() > 0.001, 'the IMU must be noisy'


def test_small_simulated_study_matches_the_flume_table(tmp_path):
    # One short recording per grid value of all seven experiments (81 recordings, about
    # 3 s): the fidelity check against the study's measured C2 (analysis.fidelity).
    # Mean rho over seeds 7 to 10 was 0.56 to 0.73 (0.45 on the simulator before issue 14,
    # seed 11 full size); yaw's rho 0.82 to 0.92 since the follower turns about its
    # holding rod (it was -0.2 turning about its centre).
    from lateral_line_estimator.analysis.fidelity import fidelity
    from lateral_line_estimator.cli import main

    assert main(['simulate', '--experiment', 'all', '--out', str(tmp_path), '--seed', '7',
                 '--recordings', '1', '--samples', '100', '--lead-in-s', '1',
                 '--warmup-s', '3']) == 0
    report = fidelity(tmp_path)
    summary = report['summary']
    assert report['missing'] == []
    assert summary['mean_rho'] > 0.5, summary
    for name in ('d', 'phi', 'alpha', 'beta'):
        assert report['experiments'][name]['rho'] > 0.6, (name, report['experiments'][name])
    assert 1 / 1.5 < summary['median_ratio'] < 1.5, summary
    for name in ('d', 'A', 'phi', 'beta'):
        assert 0.5 < summary['p0_c2_ratio'][name] < 1.5, (name, summary['p0_c2_ratio'])
