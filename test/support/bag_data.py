"""
A small two-state bundle and a short recorded yaw sweep, for the bag tests.

The bundle is trained the robot's way (simulated study recordings through the package's
pretreatment and features, small forests); the sweep is recorded with ``record_bag``.
"""

import math
from pathlib import Path

from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.offline.bag_recording import record_bag, RecordSettings
from lateral_line_estimator.offline.bagio import (BagReader, BagWriter, FLOW_ON_TOPIC,
                                                  GROUND_TRUTH_TOPIC, RECORDED_TOPICS,
                                                  TYPESTORE)
from lateral_line_estimator.offline.bundle_writer import write_bundle
from lateral_line_estimator.offline.datasets import Dataset
from lateral_line_estimator.offline.training import ForestSettings, train_state_model
from lateral_line_estimator.sim.schedule import Schedule
from lateral_line_estimator.sim.study import experiment_jobs, simulate_table, StudyProtocol
import numpy as np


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


def as_a_rig_records_it(source, target, sensor_delay_ns=2_000_000, truth_lead_ns=3_000_000):
    """
    Copy bag ``source`` to ``target`` as ``ros2 bag record`` logs a real rig's session.

    The sensor messages are logged ``sensor_delay_ns`` after their stamp (on their way);
    the ground truth, which ``record`` logs at every frame's stamp, is kept only where it
    changes, logged ``truth_lead_ns`` before that frame (the rig announces a step as it
    commands it).
    """
    last = {}
    with BagReader(source) as bag, BagWriter(target) as out:
        added = set()
        for name, msgtype, log_ns, data in bag.raw_messages():
            topic, message = bag.relative(name), TYPESTORE.deserialize_cdr(data, msgtype)
            if topic not in added:
                out.add_topic(topic, msgtype, RECORDED_TOPICS[topic][1])
                added.add(topic)
            if topic not in (GROUND_TRUTH_TOPIC, FLOW_ON_TOPIC):
                out.write(topic, log_ns + sensor_delay_ns, message)
                continue
            value = np.asarray(message.data).tolist()
            if last.get(topic) != value:
                out.write(topic, log_ns - truth_lead_ns, message)
                last[topic] = value
