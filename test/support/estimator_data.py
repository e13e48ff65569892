"""
Shared material of the estimator tests: a small simulated bundle and raw recordings.

The bundle is trained the robot's way: each simulated recording starts in still water
(the tare), runs through the package's pretreatment and features, and the training
module fits small forests on them. Built once per test session (a few seconds).
"""

from pathlib import Path

from lateral_line_estimator.estimation.features import features_from_recording, FeatureSpec
from lateral_line_estimator.estimation.pretreatment import pretreat_recording, PretreatmentSettings
from lateral_line_estimator.layout import NOMINAL, STATE_SPECS
from lateral_line_estimator.offline.bundle_writer import write_bundle
from lateral_line_estimator.offline.datasets import Dataset
from lateral_line_estimator.offline.estimator_bench import simulated_frames
from lateral_line_estimator.offline.training import ForestSettings, train_state_model
from lateral_line_estimator.sim import FlumeSimulator
import numpy as np

RATE_HZ = 50.0
TARE_SAMPLES = 50
FLOW_SAMPLES = 250
SETTINGS = PretreatmentSettings(rate_hz=RATE_HZ, tare_samples=TARE_SAMPLES)
#: The small bundle's states and feature specs: yaw from the study's sample set, the
#: tail-beat frequency from a window set (a single sample cannot tell a frequency). They
#: share sensors but not all: PL2 feeds only alpha.
SPECS = {
    'f': FeatureSpec('window', ('P0', 'PL1', 'PR1'), window_s=2.0),
    'alpha': FeatureSpec('sample', ('P0', 'PL1', 'PR1', 'PL2', 'PR2')),
}
LIMITS = ForestSettings(n_estimators=12, max_leaf_nodes=128)


def simulate(state, flow_samples, seed, tare_samples=TARE_SAMPLES):
    """Return still water (the tare) then ``state`` with the flow on, as one Recording."""
    simulator = FlumeSimulator(rate_hz=RATE_HZ, seed=seed)
    still = simulator.advance(tare_samples, state, flow_on=False)
    flowing = simulator.advance(flow_samples, state)
    return type(still).concatenate([still, flowing])


def frames_of(recording):
    """Return the recording's rows as estimator frames with 50 Hz stamps."""
    return simulated_frames(recording, RATE_HZ)


def _study_dataset(state, seeds=(1, 2, 3)):
    """Return a study-style dataset of ``state`` (grid values, three recordings each)."""
    values, recording, sample, hpv, imu = [], [], [], [], []
    for value in STATE_SPECS[state].grid:
        for seed in seeds:
            raw = simulate(NOMINAL.replace(**{state: value}), FLOW_SAMPLES, seed=seed)
            treated = pretreat_recording(raw.pressure_pa, raw.accel_mps2, SETTINGS)
            rows = slice(TARE_SAMPLES, None)
            hpv.append(treated[rows])
            imu.append(raw.imu[rows])
            values.append(np.full(FLOW_SAMPLES, value))
            recording.append(np.full(FLOW_SAMPLES, seed))
            sample.append(np.arange(FLOW_SAMPLES))
    return Dataset(
        path=Path(f'{state}.csv'), states=(state,), values=np.concatenate(values),
        recording=np.concatenate(recording), sample=np.concatenate(sample),
        hpv=np.concatenate(hpv), imu=np.concatenate(imu),
        metadata={'rate_hz': RATE_HZ, 'smoothing': SETTINGS.smoothing.to_dict(),
                  'tare_samples': TARE_SAMPLES, 'simulated': True})


def build_small_bundle(path):
    """Train the small bundle (f, alpha) into ``path``; return ``path``."""
    models = {state: train_state_model(_study_dataset(state), state, spec, LIMITS,
                                       cv_splits=0, dataset_name=f'{state} (test)')
              for state, spec in SPECS.items()}
    write_bundle(path, models, SETTINGS, {'directory': 'test', 'simulated': True})
    return path


def window_hpv_features(recording, spec):
    """Return the offline features (T, k) of a raw recording: batch pretreatment + features."""
    hpv = pretreat_recording(recording.pressure_pa, recording.accel_mps2, SETTINGS)
    return features_from_recording(hpv, recording.imu, spec, RATE_HZ)
