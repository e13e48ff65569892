"""
A small two-state bundle and a short recorded yaw sweep, for the bag tests.

The bundle is trained the robot's way (simulated study recordings through the package's
pretreatment and features, small forests); the sweep is recorded with ``record_bag``.
"""

import math
from pathlib import Path

from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.offline.bag_recording import record_bag, RecordSettings
from lateral_line_estimator.offline.bundle_writer import write_bundle
from lateral_line_estimator.offline.datasets import Dataset
from lateral_line_estimator.offline.training import ForestSettings, train_state_model
from lateral_line_estimator.sim.schedule import Schedule
from lateral_line_estimator.sim.study import experiment_jobs, simulate_table, StudyProtocol


DEG = math.pi / 180.0
RATE_HZ = 50.0
PROTOCOL = StudyProtocol(recordings=1, samples=100, lead_in_s=1.0, warmup_s=1.0)
#: A study-style sample set and a window set (different warm-ups).
SPECS = {
    'A': FeatureSpec('window', ('P0', 'PL1', 'PR1'), window_s=1.0),
    'alpha': FeatureSpec('sample', ('P0', 'PL1', 'PR1', 'PL2', 'PR2')),
}
SWEEP_VALUES = (-20 * DEG, 0.0, 20 * DEG)
SWEEP = Schedule.sweep('alpha', SWEEP_VALUES, 3.0, lead_in_s=2.0)
SWEEP_SEED = 3
LEAD_IN_FRAMES = 100
SWEEP_FRAMES = 550


def build_bag_bundle(path):
    """Train the small two-state bundle (A, alpha) into ``path``; return ``path``."""
    models = {}
    for state, spec in SPECS.items():
        table = simulate_table(experiment_jobs(state, PROTOCOL), PROTOCOL)
        dataset = Dataset(
            path=Path(f'{state}.csv'), states=(state,), values=table.values,
            recording=table.recording, sample=table.sample, hpv=table.hpv, imu=table.imu,
            metadata={'rate_hz': RATE_HZ, 'smoothing': PROTOCOL.smoothing.to_dict(),
                      'tare_samples': PROTOCOL.tare_samples})
        models[state] = train_state_model(
            dataset, state, spec, ForestSettings(n_estimators=12, max_leaf_nodes=128),
            cv_splits=0, dataset_name=f'{state} (test)')
    write_bundle(path, models, PROTOCOL.pretreatment, {'directory': 'test', 'simulated': True})
    return path


def record_sweep_bag(path):
    """Record the short yaw sweep into the bag ``path``; return ``path``."""
    record_bag(path, SWEEP, RecordSettings(seed=SWEEP_SEED))
    return path
