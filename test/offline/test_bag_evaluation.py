"""
Offline evaluation on bags: equal to the estimator on the same frames, honest exclusions.

A small bundle is trained here the robot's way (simulated study recordings through the
package's pretreatment and features, small forests), and a short yaw sweep is recorded
with ``record_bag``; both are built once per session and shared with test_bag_replay.py.
"""

import json
import math

from lateral_line_estimator import cli
from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.estimator import EstimateFlag, OnlineEstimator, SensorFrame
from lateral_line_estimator.estimation.settings import EstimatorSettings, read_params_file
from lateral_line_estimator.frame_record import FRAME_TOPIC
from lateral_line_estimator.layout import NOMINAL
from lateral_line_estimator.offline.bag_evaluation import (bag_metrics, estimate_bag,
                                                           tare_frames_with_flow,
                                                           wrong_rate_frames)
from lateral_line_estimator.offline.bag_recording import record_bag, RecordSettings
from lateral_line_estimator.offline.bagio import (BagReader, BagWriter, RECORDED_TOPICS,
                                                  recorded_topics, TYPESTORE)
from lateral_line_estimator.sim import FlumeSimulator
from lateral_line_estimator.sim.schedule import Schedule
import numpy as np
import pytest
from support.bag_data import (as_a_rig_records_it, DEG, LEAD_IN_FRAMES, PROTOCOL, RATE_HZ,
                              SPECS, SWEEP, SWEEP_FRAMES, SWEEP_SEED, SWEEP_VALUES)


def copy_bag(source, target, keep, namespace=''):
    """Copy the messages ``keep(relative topic, frame index)`` accepts, under ``namespace``."""
    with BagReader(source) as bag, BagWriter(target, namespace=namespace) as out:
        start, added = bag.start_time_ns, set()
        for name, msgtype, log_ns, data in bag.raw_messages():
            topic = bag.relative(name)
            index = round((log_ns - start) * RATE_HZ * 1e-9)
            if not keep(topic, index):
                continue
            if topic not in added:
                out.add_topic(topic, msgtype, RECORDED_TOPICS[topic][1])
                added.add(topic)
            out.write(topic, log_ns, TYPESTORE.deserialize_cdr(data, msgtype))


@pytest.fixture(scope='module')
def bundle(bag_bundle):
    return load_bundle(bag_bundle)


@pytest.fixture(scope='module')
def bag(sweep_bag):
    return sweep_bag


@pytest.fixture(scope='module')
def estimates(bundle, bag):
    return estimate_bag(bundle, bag)


def same(a, b):
    return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)


def test_bag_estimates_equal_the_estimator_on_the_simulated_frames(bundle, estimates):
    recording = FlumeSimulator(rate_hz=RATE_HZ, seed=SWEEP_SEED).run(SWEEP)
    assert len(estimates.stamp_ns) == len(recording) == SWEEP_FRAMES
    assert set(np.diff(estimates.stamp_ns)) == {20_000_000}
    assert estimates.sync_counts.complete == SWEEP_FRAMES
    estimator = OnlineEstimator(bundle)
    # The wire carries whole pascals (the simulator quantises to them) and mm/s^2, mrad/s.
    for i, stamp in enumerate(estimates.stamp_ns):
        frame = SensorFrame(int(stamp), recording.pressure_pa[i],
                            np.round(recording.accel_mps2[i] * 1000) / 1000,
                            np.round(recording.gyro_radps[i] * 1000) / 1000)
        result = estimator.update(frame)
        for state in SPECS:
            assert same(result.estimates[state].value, estimates.values[state][i])
            assert same(result.estimates[state].std, estimates.stds[state][i])
            assert result.estimates[state].flags.value == estimates.flags[state][i]
    np.testing.assert_array_equal(estimates.truth, recording.state)
    np.testing.assert_array_equal(estimates.flow_on, recording.flow_on)


def test_metrics_leave_out_the_lead_in_and_the_warm_up_and_count_them(estimates):
    metrics = bag_metrics(estimates)
    assert set(metrics) == set(SPECS)
    for state, entry in metrics.items():
        excluded = entry['excluded']
        assert entry['n'] + sum(excluded.values()) == SWEEP_FRAMES
        assert excluded['lead_in'] == LEAD_IN_FRAMES
        assert excluded['warm_up'] >= estimates.settle_frames[state]
        assert excluded['no_truth'] == 0
        usable = (estimates.flags[state] == 0) & estimates.flow_on
        assert entry['n'] <= usable.sum()
    alpha = metrics['alpha']
    # Shares of the published stds over the same usable frames as the MAE.
    for share in (alpha['coverage_1std'], alpha['coverage_2std']):
        assert share * alpha['n'] == pytest.approx(round(share * alpha['n']))
    assert 0 < alpha['coverage_1std'] <= alpha['coverage_2std'] <= 1
    assert [value for value, _ in alpha['mae_per_value']] == pytest.approx(list(SWEEP_VALUES))
    assert alpha['mae'] < 8 * DEG and alpha['r2'] > 0.7
    # A held fin amplitude: a single true value, so R^2 is undefined. The A model saw
    # no yaw: at +-20 deg its features leave the training range and are flagged.
    assert math.isnan(metrics['A']['r2']) and metrics['A']['n'] > 0
    out_of_range = (estimates.flags['A'] & EstimateFlag.OUT_OF_RANGE.value) != 0
    assert 0 < metrics['A']['excluded']['flagged'] <= (out_of_range & estimates.flow_on).sum()
    assert ((estimates.flags['A'] & EstimateFlag.WARMING_UP.value) != 0).sum() > 0


def test_truth_sent_on_change_and_logged_on_receipt_gives_the_same_metrics(
        tmp_path, bundle, bag, estimates):
    """A real rig's bag: each frame gets the last set point logged at or before its stamp."""
    received = tmp_path / 'received'
    as_a_rig_records_it(bag, received)
    again = estimate_bag(bundle, received)
    np.testing.assert_array_equal(again.truth, estimates.truth)
    np.testing.assert_array_equal(again.flow_on, estimates.flow_on)
    # As JSON, whose NaN (an undefined R^2) equals itself.
    assert json.dumps(bag_metrics(again)) == json.dumps(bag_metrics(estimates))


def test_evaluate_command_prints_json_and_writes_csv_metrics_and_plots(
        tmp_path, capsys, bundle, bag):
    out = tmp_path / 'report'
    code = cli.main(['evaluate', '--models', str(bundle.path), '--bag', str(bag), '--json',
                     '--out', str(out)])
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    assert set(printed) == set(SPECS)
    for entry in printed.values():
        assert isinstance(entry['n'], int) and entry['n'] > 0
        assert entry['mae'] >= 0 and {'lead_in', 'warm_up'} <= set(entry['excluded'])
    assert printed['A']['r2'] is None and 0.7 < printed['alpha']['r2'] <= 1
    assert json.loads((out / 'metrics.json').read_text()) == printed
    lines = (out / 'estimates.csv').read_text().splitlines()
    header = lines[0].split(',')
    assert len(lines) == SWEEP_FRAMES + 1
    assert header[:5] == ['time_s', 'stamp_ns', 'A', 'A_std', 'A_flags']
    assert 'true_alpha' in header and header[-1] == 'flow_on'
    last = dict(zip(header, lines[-1].split(',')))
    assert float(last['true_alpha']) == pytest.approx(20 * DEG) and last['flow_on'] == '1'
    for state in SPECS:
        assert (out / f'{state}.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert cli.main(['evaluate', '--models', str(bundle.path), '--bag', str(bag)]) == 0
    table = capsys.readouterr().out
    assert 'left out (lead-in, warm-up' in table and f'{LEAD_IN_FRAMES}, ' in table


def test_bag_without_truth_exports_its_estimates(tmp_path, capsys, bundle, bag, estimates):
    robot = tmp_path / 'robot'
    copy_bag(bag, robot, lambda topic, _: not topic.startswith('ground_truth/'), '/fish7')
    arguments = ['evaluate', '--models', str(bundle.path), '--bag', str(robot)]
    assert cli.main(arguments) == 1
    assert 'no ground truth' in capsys.readouterr().err
    assert cli.main(arguments + ['--out', str(tmp_path / 'out'), '--json']) == 0
    printed = json.loads(capsys.readouterr().out)
    for state in SPECS:
        assert printed[state]['n'] == 0
        assert printed[state]['valid_estimates'] == int((estimates.flags[state] == 0).sum())
    lines = (tmp_path / 'out' / 'estimates.csv').read_text().splitlines()
    header = lines[0].split(',')
    assert 'true_alpha' not in header and 'alpha_std' in header
    # The same sensor data give the same estimates, ground truth or not.
    for state in SPECS:
        column = header.index(state)
        exported = [float(line.split(',')[column] or 'nan') for line in lines[1:]]
        assert same(exported, estimates.values[state])


def test_lost_messages_are_held_then_flagged_and_counted(tmp_path, bundle, bag, estimates):
    lossy = tmp_path / 'lossy'
    lost = range(300, 312)
    copy_bag(bag, lossy, lambda topic, index: not (topic == 'pressure/pl1' and index in lost))
    result = estimate_bag(bundle, lossy)
    assert result.sync_counts.partial == len(lost)
    assert len(result.stamp_ns) == SWEEP_FRAMES
    flags = result.flags['alpha']
    assert (flags[lost[0]:lost[0] + 5] == 0).all()  # held over a short gap
    assert (flags[lost[-1]] & EstimateFlag.SENSOR_MISSING.value) != 0
    metrics = bag_metrics(result)
    assert metrics['alpha']['excluded']['flagged'] >= len(lost) - 5
    assert metrics['alpha']['n'] < bag_metrics(estimates)['alpha']['n']


def test_params_file_sets_the_estimator_like_the_node(tmp_path, capsys, bundle, bag,
                                                      estimates):
    params = tmp_path / 'params.yaml'
    params.write_text('/**/estimator:\n  ros__parameters:\n    aggregation: none\n'
                      '    tare_samples: 0\n    smoothing_sigma_s: 0.0\n    range_margin: 0.3\n'
                      '    sync_timeout_s: 0.2\n    sync_hold_frames: 3\n    max_gap_s: 0.8\n')
    settings = read_params_file(params)
    assert settings == EstimatorSettings(aggregation='none', range_margin=0.3,
                                         sync_timeout_s=0.2, sync_hold_frames=3, max_gap_s=0.8)
    assert settings.sync_options() == {'timeout_s': 0.2, 'hold_frames': 3, 'max_gap_s': 0.8}
    assert cli.main(['evaluate', '--models', str(bundle.path), '--bag', str(bag), '--json',
                     '--params', str(params)]) == 0
    printed = json.loads(capsys.readouterr().out)
    direct = bag_metrics(estimate_bag(bundle, bag, settings=settings))
    assert printed['alpha']['mae'] == pytest.approx(direct['alpha']['mae'], rel=1e-12)
    default = bag_metrics(estimates)
    assert printed['alpha']['mae'] != pytest.approx(default['alpha']['mae'], rel=1e-6)


def test_a_tare_taken_with_the_flow_on_is_reported(tmp_path, capsys, bundle):
    short = tmp_path / 'short_lead_in'
    record_bag(short, Schedule.steady(NOMINAL.replace(alpha=0.2), 2.0, lead_in_s=0.6))
    assert tare_frames_with_flow(estimate_bag(bundle, short)) == PROTOCOL.tare_samples - 30
    assert cli.main(['evaluate', '--models', str(bundle.path), '--bag', str(short)]) == 0
    assert '20 frames of the tare had the flow on' in capsys.readouterr().err


def test_a_bag_of_whole_frames_gives_the_per_sensor_bags_estimates(tmp_path, capsys,
                                                                   bundle, estimates):
    # The same session recorded as the driver's lateral_line/frame only, and as both.
    frames_only, both = tmp_path / 'frames', tmp_path / 'both'
    record_bag(frames_only, SWEEP, RecordSettings(seed=SWEEP_SEED, input_topics=('frame',)))
    record_bag(both, SWEEP, RecordSettings(seed=SWEEP_SEED, input_topics=('sensors', 'frame')))
    with BagReader(frames_only) as bag:
        assert bag.inputs == ('frame',)
    with BagReader(both) as bag:
        assert bag.inputs == ('frame', 'sensors')
    runs = {'frame only': estimate_bag(bundle, frames_only),
            'both, frame input': estimate_bag(bundle, both),
            'both, sensors input': estimate_bag(
                bundle, both, settings=EstimatorSettings(input_topics='sensors'))}
    assert [run.input_topics for run in runs.values()] == ['frame', 'frame', 'sensors']
    for run in runs.values():
        assert same(run.stamp_ns, estimates.stamp_ns) and same(run.truth, estimates.truth)
        for state in SPECS:
            assert same(run.values[state], estimates.values[state])
            assert same(run.stds[state], estimates.stds[state])
            assert same(run.flags[state], estimates.flags[state])
    assert cli.main(['evaluate', '--models', str(bundle.path), '--bag', str(frames_only)]) == 0
    assert f'{SWEEP_FRAMES} frames from lateral_line/frame' in capsys.readouterr().out


def test_a_message_on_the_frame_topic_that_is_no_frame_record_is_counted_and_skipped(
        tmp_path, bundle):
    frames_only, damaged = tmp_path / 'frames', tmp_path / 'damaged'
    record_bag(frames_only, SWEEP, RecordSettings(seed=SWEEP_SEED, input_topics=('frame',)))
    bad_index = 300

    with BagReader(frames_only) as bag, BagWriter(damaged) as out:
        for topic, (msgtype, qos) in recorded_topics(('frame',)).items():
            out.add_topic(topic, msgtype, qos)
        for name, msgtype, log_ns, data in bag.raw_messages():
            message = TYPESTORE.deserialize_cdr(data, msgtype)
            if bag.relative(name) == FRAME_TOPIC \
                    and round((log_ns - bag.start_time_ns) * RATE_HZ * 1e-9) == bad_index:
                message.fields = message.fields[:3]  # another publisher's cloud
            out.write(bag.relative(name), log_ns, message)
    result = estimate_bag(bundle, damaged)
    assert result.bad_frame_messages == 1
    assert len(result.stamp_ns) == SWEEP_FRAMES - 1


def test_a_bag_at_another_rate_than_the_bundles_is_flagged_and_said(tmp_path, capsys, bundle):
    fast = tmp_path / 'fast'
    record_bag(fast, Schedule.steady(NOMINAL.replace(alpha=0.2), 2.0, lead_in_s=2.0),
               RecordSettings(rate_hz=1.2 * RATE_HZ))
    result = estimate_bag(bundle, fast)
    assert wrong_rate_frames(result) == len(result.stamp_ns) - PROTOCOL.tare_samples
    assert result.frame_rate_hz == pytest.approx(1.2 * RATE_HZ)
    assert cli.main(['evaluate', '--models', str(bundle.path), '--bag', str(fast)]) == 0
    assert (f'frames flagged WRONG_RATE: the bag holds {1.2 * RATE_HZ:.1f} frames/s'
            in capsys.readouterr().err)


def test_a_bag_at_twice_the_bundles_rate_is_averaged_to_it(tmp_path, bundle):
    fast = tmp_path / 'fast'
    record_bag(fast, Schedule.steady(NOMINAL.replace(alpha=0.2), 10.0, lead_in_s=2.0),
               RecordSettings(rate_hz=2 * RATE_HZ))
    result = estimate_bag(bundle, fast)
    assert wrong_rate_frames(result) == 0
    assert result.frame_rate_hz == pytest.approx(2 * RATE_HZ)
    # One row per bundle period: every other frame closes a block.
    steps = np.diff(result.stamp_ns)
    assert steps.tolist() == [round(1e9 / RATE_HZ)] * len(steps)
    alpha = bag_metrics(result)['alpha']
    assert alpha['n'] > 100 and alpha['mae'] < 8 * DEG
