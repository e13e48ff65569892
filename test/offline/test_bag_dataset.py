"""
Bags with ground truth turned into datasets: the robot's frames and pretreatment.

Sessions are recorded with ``record_bag`` (the driver's byte path) and converted with
``bag_rows`` and ``lateral-line dataset`` (joint and study protocols); the HPVs must be
those the estimator node's streaming pretreatment forms from the same frames.
"""

import json

from lateral_line_estimator import cli
from lateral_line_estimator.estimation.pretreatment import (PretreatmentSettings,
                                                            StreamPretreatment)
from lateral_line_estimator.frame_record import FRAME_TOPIC
from lateral_line_estimator.layout import NOMINAL, STATES
from lateral_line_estimator.offline.bag_dataset import (bag_rows, BagRows, join_rows,
                                                        swept_state)
from lateral_line_estimator.offline.bag_evaluation import BagFrames
from lateral_line_estimator.offline.bag_recording import record_bag, RecordSettings
from lateral_line_estimator.offline.bagio import (BagReader, BagWriter, FLOW_ON_TOPIC,
                                                  GROUND_TRUTH_TOPIC, recorded_topics,
                                                  TYPESTORE)
from lateral_line_estimator.offline.datasets import read_dataset
from lateral_line_estimator.sim.schedule import Schedule
import numpy as np
import pytest
from support.bag_data import as_a_rig_records_it

RATE_HZ = 50.0
#: A short tare (1 s) keeps the sessions short; the lead-in covers it.
PRETREATMENT = PretreatmentSettings(tare_samples=50)
YAWS = (0.0, 0.2, -0.3)
STEP_S, WARMUP_S, LEAD_IN_S = 3.0, 1.0, 1.2


@pytest.fixture(scope='module')
def session(tmp_path_factory):
    """Record a yaw sweep, three 3 s steps after 1.2 s of still water, as whole frames."""
    path = tmp_path_factory.mktemp('sessions') / 'sweep'
    record_bag(path, Schedule.sweep('alpha', YAWS, STEP_S, lead_in_s=LEAD_IN_S),
               RecordSettings(seed=3, input_topics=('frame',)))
    return path


def test_each_step_after_its_warm_up_is_one_recording_of_consecutive_samples(session):
    rows = bag_rows(session, PRETREATMENT, WARMUP_S)
    per_step = round((STEP_S - WARMUP_S) * RATE_HZ)
    assert rows.frames == round((LEAD_IN_S + len(YAWS) * STEP_S) * RATE_HZ)
    assert rows.recordings == len(YAWS) and len(rows.sample) == len(YAWS) * per_step
    for number, yaw in enumerate(YAWS):
        mine = rows.recording == number
        assert list(rows.sample[mine]) == list(range(per_step))
        assert set(rows.values[mine, STATES.index('alpha')]) == {yaw}
    others = [STATES.index(state) for state in STATES if state != 'alpha']
    np.testing.assert_array_equal(rows.values[:, others],
                                  np.tile([NOMINAL.as_array()[k] for k in others],
                                          (len(rows.sample), 1)))
    assert np.isfinite(rows.hpv).all() and np.isfinite(rows.imu).all()


def test_the_hpvs_are_the_estimator_nodes_streaming_pretreatment(session):
    rows = bag_rows(session, PRETREATMENT, WARMUP_S)
    stream = StreamPretreatment(PRETREATMENT)
    stream.start_tare()
    with BagReader(session) as bag:
        streamed = [stream.push(frame.pressure_pa, frame.accel_mps2)
                    for frame in BagFrames(bag)]
    lead_in = round(LEAD_IN_S * RATE_HZ)
    per_step, warmup = round((STEP_S - WARMUP_S) * RATE_HZ), round(WARMUP_S * RATE_HZ)
    kept = [lead_in + step * round(STEP_S * RATE_HZ) + warmup + k
            for step in range(len(YAWS)) for k in range(per_step)]
    np.testing.assert_allclose(rows.hpv, np.array([streamed[k] for k in kept]),
                               rtol=0, atol=1e-9)


def test_lost_frames_start_a_new_recording_after_another_warm_up(session, tmp_path):
    gappy = tmp_path / 'gappy'
    lost = range(300, 305)  # in the second step
    with BagReader(session) as bag, BagWriter(gappy) as out:
        for topic, (msgtype, qos) in recorded_topics(('frame',)).items():
            out.add_topic(topic, msgtype, qos)
        for name, msgtype, log_ns, data in bag.raw_messages():
            index = round((log_ns - bag.start_time_ns) * RATE_HZ * 1e-9)
            if index not in lost:
                out.write(bag.relative(name), log_ns, TYPESTORE.deserialize_cdr(data, msgtype))
    whole = bag_rows(session, PRETREATMENT, WARMUP_S)
    rows = bag_rows(gappy, PRETREATMENT, WARMUP_S)
    assert rows.recordings == whole.recordings + 1
    # The second step keeps its rows up to the gap, then loses the lost frames and the
    # warm-up after them; what follows is a recording of its own.
    warmup = round(WARMUP_S * RATE_HZ)
    before_gap = lost[0] - (round((LEAD_IN_S + STEP_S) * RATE_HZ) + warmup)
    assert len(rows.sample) == len(whole.sample) - (lost[-1] + 1 + warmup - lost[0])
    assert list(rows.sample[rows.recording == 1]) == list(range(before_gap))


def test_truth_sent_on_change_and_logged_on_receipt_labels_the_same_rows(session,
                                                                         tmp_path):
    """A real rig's bag: set points published when they change, logged as they arrive."""
    received = tmp_path / 'received'
    as_a_rig_records_it(session, received)
    with BagReader(received) as bag:
        frames = BagFrames(bag)
        stamps = [frame.stamp_ns for frame in frames]
        # Before its first message a topic says nothing: no truth, no flow.
        early = frames.truth_at([stamps[0] - 10_000_000])
        assert np.isnan(early[0]).all() and not early[1].any()
    whole, rows = bag_rows(session, PRETREATMENT, WARMUP_S), bag_rows(received, PRETREATMENT,
                                                                      WARMUP_S)
    assert rows.frames == whole.frames
    for name in ('values', 'recording', 'sample', 'hpv'):
        np.testing.assert_array_equal(getattr(rows, name), getattr(whole, name))


def test_bags_without_truth_or_flow_at_another_rate_or_without_still_water_are_refused(
        session, tmp_path):
    def rewritten(name, topics, edit=None):
        """Copy ``topics`` of the session, each message through ``edit(topic, message)``."""
        with BagReader(session) as bag, BagWriter(tmp_path / name) as out:
            for topic in topics:
                out.add_topic(topic, *recorded_topics(('frame',))[topic])
            for absolute, msgtype, log_ns, data in bag.raw_messages():
                topic, message = bag.relative(absolute), TYPESTORE.deserialize_cdr(data, msgtype)
                if topic in topics:
                    out.write(topic, log_ns, message if edit is None else edit(topic, message))
        return tmp_path / name

    every_topic = (FRAME_TOPIC, GROUND_TRUTH_TOPIC, FLOW_ON_TOPIC)
    no_truth = rewritten('no_truth', (FRAME_TOPIC,))
    no_flow = rewritten('no_flow', every_topic[:2])
    noise = np.random.default_rng(0)

    def measured(topic, message):
        # A tracker's reading, not a set point: the yaw wanders by a few tenths of a degree.
        if topic == GROUND_TRUTH_TOPIC:
            message.data = message.data.copy()
            message.data[STATES.index('alpha')] += noise.normal(0.0, 0.005)
        return message

    noisy = rewritten('noisy', every_topic, measured)
    still = rewritten('still', every_topic, lambda topic, message: message
                      if topic != FLOW_ON_TOPIC else type(message)(data=False))
    fast, flowing = tmp_path / 'fast', tmp_path / 'flowing'
    record_bag(fast, Schedule.steady(NOMINAL, 2.0, lead_in_s=1.2),
               RecordSettings(rate_hz=1.2 * RATE_HZ, input_topics=('frame',)))
    record_bag(flowing, Schedule.steady(NOMINAL, 3.0, lead_in_s=0.5),
               RecordSettings(input_topics=('frame',)))
    with pytest.raises(ValueError, match='no ground truth'):
        bag_rows(no_truth, PRETREATMENT)
    with pytest.raises(ValueError, match='no ground_truth/flow_on'):
        bag_rows(no_flow, PRETREATMENT)
    with pytest.raises(ValueError, match='no row: the longest stretch .* lasts 0.02 s, .* '
                                         r'changed at \d+ of \d+ flow-on frames: a measured'):
        bag_rows(noisy, PRETREATMENT, WARMUP_S)
    with pytest.raises(ValueError, match='no row: the flow is never on'):
        bag_rows(still, PRETREATMENT, WARMUP_S)
    with pytest.raises(ValueError, match='frames come at 60.0 Hz, the pretreatment is at 50'):
        bag_rows(fast, PRETREATMENT)
    with pytest.raises(ValueError, match='the flow is on during the first 50 samples'):
        bag_rows(flowing, PRETREATMENT)


def test_a_rig_at_four_times_the_rate_gives_the_same_recordings_averaged(session, tmp_path):
    fast = tmp_path / 'fast'
    record_bag(fast, Schedule.sweep('alpha', YAWS, STEP_S, lead_in_s=LEAD_IN_S),
               RecordSettings(seed=3, rate_hz=4 * RATE_HZ, input_topics=('frame',)))
    rows = bag_rows(fast, PRETREATMENT, WARMUP_S)
    at_rate = bag_rows(session, PRETREATMENT, WARMUP_S)
    assert rows.frames == pytest.approx(4 * at_rate.frames, abs=4)
    assert rows.recordings == at_rate.recordings == len(YAWS)
    for recording in range(len(YAWS)):
        assert abs((rows.recording == recording).sum()
                   - (at_rate.recording == recording).sum()) <= 1
    assert np.unique(rows.values[:, STATES.index('alpha')]).tolist() == sorted(YAWS)

    def mean_hpv(of):
        return np.array([of.hpv[of.recording == k].mean(axis=0) for k in range(len(YAWS))])

    # Each step's mean HPVs lie within a few Pa of that step's at the rate (yaw steps move
    # them by 11 Pa or more), so the same wake reaches the forests.
    distance = np.abs(mean_hpv(rows)[:, None] - mean_hpv(at_rate)[None]).max(axis=2)
    assert distance.argmin(axis=1).tolist() == list(range(len(YAWS)))
    assert distance.diagonal().max() < 3.0


def train(data, out, protocol, state):
    """Run ``lateral-line train`` on ``data`` for one state, small and quick; its exit code."""
    return cli.main(['train', '--data', str(data), '--out', str(out), '--protocol', protocol,
                     '--states', state, '--sensors', 'all', '--features', 'window',
                     '--window-s', '0.5', '--n-estimators', '5', '--cv-splits', '2',
                     '--n-jobs', '1'])


def test_the_dataset_command_writes_what_train_reads(session, tmp_path, capsys):
    out = tmp_path / 'data'
    assert cli.main(['dataset', '--bag', str(session), '--bag', str(session), '--out',
                     str(out), '--warmup-s', str(WARMUP_S), '--tare-samples', '50', '--imu',
                     '--simulated']) == 0
    dataset = read_dataset(out / 'joint.csv')
    per_step = round((STEP_S - WARMUP_S) * RATE_HZ)
    assert len(dataset.sample) == 2 * len(YAWS) * per_step
    assert len(np.unique(dataset.recording)) == 2 * len(YAWS)  # numbered across bags
    metadata = json.loads((out / 'pretreatment.json').read_text())
    assert metadata['simulated'] is True and metadata['tare_samples'] == 50
    assert metadata['experiments']['joint']['rows'] == len(dataset.sample)
    models = tmp_path / 'models'
    assert train(out, models, 'joint', 'alpha') == 0
    assert (models / 'manifest.json').exists()
    capsys.readouterr()
    assert cli.main(['dataset', '--bag', str(session), '--out', str(out)]) == 1
    assert 'holds a dataset already' in capsys.readouterr().err
    (out / 'pretreatment.json').unlink()
    assert cli.main(['dataset', '--bag', str(session), '--out', str(out), '--warmup-s',
                     str(WARMUP_S), '--tare-samples', '50']) == 1
    assert 'joint.csv exists already' in capsys.readouterr().err


def _rows(values):
    """Return BagRows of one recording per row of ``values`` (n, 7), one sample each."""
    count = len(values)
    return BagRows(values=np.asarray(values, dtype=float), recording=np.arange(count),
                   sample=np.zeros(count, dtype=int), hpv=np.zeros((count, 9)),
                   imu=np.zeros((count, 6)), frames=count)


def test_a_session_belongs_to_the_one_state_it_moves_off_nominal(session):
    assert swept_state(bag_rows(session, PRETREATMENT, WARMUP_S), session) == 'alpha'
    nominal = NOMINAL.as_array()
    pitched = nominal.copy()
    pitched[STATES.index('beta')] = 0.1
    # Set points that went through a float32 on the rig still count as nominal.
    rounded = np.float32(nominal).astype(float)
    assert swept_state(_rows([rounded, pitched]), 'pitch') == 'beta'
    both = pitched.copy()
    both[STATES.index('A')] = 0.2
    with pytest.raises(ValueError, match='formation: the states A, beta leave their nominal '
                                         'values.*--protocol joint'):
        swept_state(_rows([pitched, both]), 'formation')
    with pytest.raises(ValueError, match='still: every row has the nominal states'):
        swept_state(_rows([nominal, nominal]), 'still')


def test_joined_bags_number_their_recordings_one_after_the_other():
    first, second = _rows(np.zeros((3, 7))), _rows(np.ones((2, 7)))
    joined = join_rows([first, second])
    assert list(joined.recording) == [0, 1, 2, 3, 4] and joined.frames == 5
    np.testing.assert_array_equal(joined.values, np.vstack([first.values, second.values]))


def test_study_sessions_become_the_files_that_fidelity_and_train_read(session, tmp_path,
                                                                      capsys):
    amplitudes = (0.1, 0.3)
    sweep = tmp_path / 'amplitude'
    record_bag(sweep, Schedule.sweep('A', amplitudes, STEP_S, lead_in_s=LEAD_IN_S),
               RecordSettings(seed=4, input_topics=('frame',)))
    out = tmp_path / 'study'
    assert cli.main(['dataset', '--protocol', 'study', '--bag', str(session), '--bag',
                     str(sweep), '--bag', str(session), '--out', str(out), '--warmup-s',
                     str(WARMUP_S), '--tare-samples', '50', '--simulated']) == 0
    per_step = round((STEP_S - WARMUP_S) * RATE_HZ)
    yaw = read_dataset(out / 'alpha.csv')
    assert yaw.states == ('alpha',) and len(yaw.sample) == 2 * len(YAWS) * per_step
    assert set(yaw.values) == set(YAWS)
    assert len(np.unique(yaw.recording)) == 2 * len(YAWS)  # both bags, numbered across
    amplitude = read_dataset(out / 'A.csv')
    assert set(amplitude.values) == set(amplitudes)
    np.testing.assert_array_equal(np.unique(amplitude.recording), [0, 1])
    metadata = json.loads((out / 'pretreatment.json').read_text())
    assert metadata['experiments'] == {
        'alpha': {'file': 'alpha.csv', 'rows': len(yaw.sample), 'recordings': 6},
        'A': {'file': 'A.csv', 'rows': len(amplitude.sample), 'recordings': 2}}
    capsys.readouterr()
    assert cli.main(['fidelity', '--data', str(out), '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report['experiments']) == {'alpha', 'A'}
    # A few values, not the study's grids: only the ranks (rho) compare.
    assert sorted(report['summary']['off_grid']) == ['A', 'alpha']
    # The grouped cross-validation holds out recordings per value: the yaw sweep, recorded
    # twice, has two of each; the amplitude sweep, once, is refused.
    models = tmp_path / 'models'
    assert train(out, models, 'study', 'alpha') == 0
    assert (models / 'manifest.json').exists()
    capsys.readouterr()
    assert train(out, tmp_path / 'refused', 'study', 'A') == 1
    assert 'at least two recordings per value' in capsys.readouterr().err
