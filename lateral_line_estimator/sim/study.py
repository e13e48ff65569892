"""
The study's experiments, simulated: recordings of held states turned into HPV tables.

Each recording is one flume run as the robot sees it: still water at the recording's
posture (the tare), then the flow on. Its HPVs are formed by the robot's own
pretreatment (``pretreatment.pretreat_recording``: tare, hydrostatic compensation,
causal smoothing), the warm-up is dropped (smoothing window, and the seconds the wake
needs to reach past the body) and ``samples`` consecutive samples are kept. Every
recording has its own random stream derived from (seed, experiment, value, recording),
so a file does not depend on the order of simulation nor on what else was simulated.
"""

from dataclasses import dataclass
import zlib

from lateral_line_estimator.estimation.pretreatment import (pretreat_recording,
                                                            PretreatmentSettings,
                                                            SmoothingSettings)
from lateral_line_estimator.layout import NOMINAL, RelativeState, STATE_SPECS, STATES
from lateral_line_estimator.sim.config import SimConfig
from lateral_line_estimator.sim.flume import FlumeSimulator, Recording
import numpy as np


@dataclass(frozen=True)
class StudyProtocol:
    """
    How each simulated recording is made (SI units).

    ``lead_in_s``: still water at the posture before the flow starts, s (the tare);
    ``warmup_s``: flow-on seconds dropped before ``samples`` are kept (the wake's first
    vortices need about 3 s to pass the body); ``recordings`` per grid value.
    """

    rate_hz: float = 50.0
    recordings: int = 5
    samples: int = 250
    lead_in_s: float = 5.0
    warmup_s: float = 4.0
    smoothing: SmoothingSettings = SmoothingSettings()
    seed: int = 0

    def __post_init__(self):
        if self.recordings < 1 or self.samples < 1:
            raise ValueError('recordings and samples must be at least 1')
        if self.tare_samples < 1:
            raise ValueError(f'lead_in_s={self.lead_in_s} s holds no sample at {self.rate_hz} Hz')
        if self.warmup_samples < self.smoothing.window_samples(self.rate_hz):
            raise ValueError(f'warmup_s={self.warmup_s} s is shorter than the smoothing window')

    @property
    def tare_samples(self):
        """Return the still-water samples of each recording (its tare)."""
        return int(round(self.lead_in_s * self.rate_hz))

    @property
    def warmup_samples(self):
        """Return the flow-on samples dropped before the kept ones."""
        return int(round(self.warmup_s * self.rate_hz))

    @property
    def pretreatment(self):
        """Return the robot's pretreatment settings these HPVs are formed with."""
        return PretreatmentSettings(rate_hz=self.rate_hz, smoothing=self.smoothing,
                                    tare_samples=self.tare_samples)


def recording_seed(seed, experiment, value, recording):
    """Return the ``SeedSequence`` of one recording from (seed, experiment, value, recording)."""
    key = zlib.crc32(f'{experiment}|{float(value)!r}|{int(recording)}'.encode())
    return np.random.SeedSequence([int(seed), key])


@dataclass(frozen=True)
class StateStep:
    """
    A recording whose relative state steps once, at kept sample ``sample``.

    ``before`` holds for the tare, the warm-up and the kept samples before ``sample``;
    ``after`` from kept sample ``sample`` on (both ``layout.RelativeState``, SI).
    """

    before: RelativeState
    after: RelativeState
    sample: int


def simulate_recording(state, protocol, config=SimConfig(), seed=0):
    """
    Return (hpv (samples, 9) Pa, imu (samples, 6), raw ``Recording``) of one recording.

    ``state`` is a ``layout.RelativeState`` (SI) held throughout, or a :class:`StateStep`;
    ``hpv`` is the kept, smoothed HPV and ``imu`` the same samples' unsmoothed IMU
    readings.
    """
    step = state if isinstance(state, StateStep) else StateStep(state, state, protocol.samples)
    if not 0 <= step.sample <= protocol.samples:
        raise ValueError(f'the step at kept sample {step.sample} lies outside the '
                         f'{protocol.samples} kept samples')
    simulator = FlumeSimulator(config, protocol.rate_hz, seed)
    still = simulator.advance(protocol.tare_samples, step.before, flow_on=False)
    flowing = simulator.advance(protocol.warmup_samples + step.sample, step.before)
    stepped = simulator.advance(protocol.samples - step.sample, step.after)
    raw = Recording.concatenate([still, flowing, stepped])
    hpv = pretreat_recording(raw.pressure_pa, raw.accel_mps2, protocol.pretreatment,
                             slice(0, protocol.tare_samples))
    kept = slice(len(raw) - protocol.samples, len(raw))
    return hpv[kept], raw.imu[kept], raw


@dataclass(frozen=True)
class Table:
    """Rows of one dataset file: ``values`` (n,) or (n, 7), ids, HPV (n, 9), IMU (n, 6)."""

    values: np.ndarray
    recording: np.ndarray
    sample: np.ndarray
    hpv: np.ndarray
    imu: np.ndarray


def _table(parts, protocol):
    values, hpvs, imus = zip(*parts)
    count = len(parts)
    return Table(
        values=np.concatenate(values),
        recording=np.repeat(np.arange(count), protocol.samples),
        sample=np.tile(np.arange(protocol.samples), count),
        hpv=np.vstack(hpvs), imu=np.vstack(imus))


def experiment_jobs(name, protocol):
    """Return the (state, seed, value) of every recording of study experiment ``name``."""
    if name not in STATES:
        raise ValueError(f'unknown experiment {name!r}; known: {list(STATES)}')
    return [(NOMINAL.replace(**{name: value}),
             recording_seed(protocol.seed, name, value, index * protocol.recordings + r),
             value)
            for index, value in enumerate(STATE_SPECS[name].grid)
            for r in range(protocol.recordings)]


def _joint_draw(rng, drawn_states):
    """Return seven values drawn inside the grid ranges, all but ``drawn_states`` nominal."""
    values = np.array([rng.uniform(min(STATE_SPECS[name].grid), max(STATE_SPECS[name].grid))
                       for name in STATES])
    if drawn_states < len(STATES):
        nominal = np.ones(len(STATES), dtype=bool)
        nominal[rng.choice(len(STATES), drawn_states, replace=False)] = False
        values[nominal] = NOMINAL.as_array()[nominal]
    return values


def _check_drawn_states(drawn_states):
    if not 1 <= drawn_states <= len(STATES):
        raise ValueError(f'the states drawn per recording (--joint-states) must be 1 to '
                         f'{len(STATES)}, got {drawn_states}')


def joint_jobs(count, protocol, drawn_states=len(STATES)):
    """
    Return (state, seed, values) of ``count`` joint recordings.

    Each recording draws all seven states uniformly inside their grid ranges from its
    own stream, so recording ``r`` is the same whatever ``count`` is. With
    ``drawn_states`` below seven, that many of them, chosen at random per recording,
    keep their draw and the others sit at their nominal values: the ground between the
    study's one-at-a-time protocol and a formation where everything moves.
    """
    _check_drawn_states(drawn_states)
    jobs = []
    for r in range(count):
        draw_seed, sim_seed = recording_seed(protocol.seed, 'joint', r, r).spawn(2)
        values = _joint_draw(np.random.default_rng(draw_seed), drawn_states)
        jobs.append((RelativeState.from_array(values), sim_seed, values))
    return jobs


def stepped_joint_jobs(count, protocol, drawn_states=len(STATES)):
    """
    Return (``StateStep``, seed, values (samples, 7)) of ``count`` stepped joint recordings.

    Each draws two joint states as :func:`joint_jobs` does and steps from the first to
    the second at a kept sample drawn uniformly, so that its feature windows reach back
    over the step by any share: the windows a robot sees for a few seconds after every
    change of formation, which recordings of held states never show. Each row is
    labelled with the state it was sampled under. Their streams are their own
    (experiment ``joint-step``), so they add to a joint file without changing its
    held-state recordings.
    """
    _check_drawn_states(drawn_states)
    jobs = []
    for r in range(count):
        draw_seed, sim_seed = recording_seed(protocol.seed, 'joint-step', r, r).spawn(2)
        rng = np.random.default_rng(draw_seed)
        before, after = (_joint_draw(rng, drawn_states) for _ in range(2))
        sample = int(rng.integers(protocol.samples))
        values = np.where(np.arange(protocol.samples)[:, None] < sample, before, after)
        step = StateStep(RelativeState.from_array(before), RelativeState.from_array(after),
                         sample)
        jobs.append((step, sim_seed, values))
    return jobs


def study_as_joint_jobs(protocol):
    """
    Return the recordings of all seven study experiments as joint jobs (seven values each).

    The same recordings as :func:`experiment_jobs` (same seeds), labelled with every
    state's value instead of the swept one's: a joint file that holds them teaches a
    model the study's one-at-a-time setting besides the random draws.
    """
    return [(state, seed, state.as_array()) for name in STATES
            for state, seed, _ in experiment_jobs(name, protocol)]


def simulate_table(jobs, protocol, config=SimConfig(), progress=None):
    """
    Simulate the recordings of ``jobs`` (from the ``*_jobs`` helpers) into a :class:`Table`.

    ``progress`` is called once per finished recording (e.g. a tqdm ``update``).
    """
    parts = []
    for state, seed, value in jobs:
        hpv, imu, _ = simulate_recording(state, protocol, config, seed)
        value = np.asarray(value, dtype=float)
        if not isinstance(state, StateStep):
            value = np.broadcast_to(value, (protocol.samples,) + value.shape)
        parts.append((value, hpv, imu))
        if progress is not None:
            progress()
    return _table(parts, protocol)
