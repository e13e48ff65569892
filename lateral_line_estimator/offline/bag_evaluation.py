"""
Offline evaluation of a model bundle on a bag: the estimator node's code path, no ROS.

The bag's sensor messages go, in log order, through the node's
``estimation.frame_sync.FrameSynchronizer`` (with the log time as the receive clock)
into ``estimation.estimator.OnlineEstimator`` with the node's settings
(``estimation.settings.EstimatorSettings``), so the estimates equal those the
``estimator`` node publishes when the bag is replayed into it (test_bag_replay.py
checks it). The frames come from the input the settings' ``input_topics`` names (the
driver's whole-frame topic by default) when the bag holds it, else from the other one:
a bag recorded on the robot may hold either or both. ``lateral-line evaluate
--bag`` takes the node's parameters from the ``/**/estimator`` section of
config/params.yaml, the file the launch file gives the node.

Ground truth (``ground_truth/relative_states``, ``ground_truth/flow_on``; optional) has
no header: each frame gets the last message of each logged at or before its stamp
(:meth:`BagFrames.truth_at`), so a rig may publish on every change, at any rate, and
``ros2 bag record`` may log it at its receive time. Metrics leave out, and count:
the still-water lead-in (``flow_on`` false); the warm-up, i.e. frames whose estimate is
taring, not tared or warming up, and the first frames after the flow starts whose
smoothing, feature and aggregation windows still reach into still water; frames the
estimator flags otherwise (sensor missing, features out of the training range); and
frames without truth. Metrics come from :func:`offline.metrics.regression_metrics`.
"""

from dataclasses import dataclass
import json
import math
from pathlib import Path

from lateral_line_estimator.estimation.estimator import EstimateFlag, OnlineEstimator
from lateral_line_estimator.estimation.frame_sync import FrameSynchronizer
from lateral_line_estimator.estimation.settings import DEFAULTS
from lateral_line_estimator.layout import STATE_SPECS, STATES
from lateral_line_estimator.offline.bagio import absolute_topic, BagReader, GROUND_TRUTH_TOPIC
from lateral_line_estimator.offline.metrics import regression_metrics
import numpy as np

#: Flags of an estimate that is not ready yet (as opposed to one that is flagged).
WARM_UP_FLAGS = EstimateFlag.NOT_TARED | EstimateFlag.TARING | EstimateFlag.WARMING_UP


@dataclass(frozen=True)
class BagEstimates:
    """
    The estimator's output over a bag, one row per estimate.

    A row per synchronised frame, or per block of frames where the bag's rate is a whole
    multiple of the bundle's (averaged to it: ``estimation/decimation.py``), stamped like
    the block's last frame. ``stamp_ns`` (n,) the rows' stamps; ``values``/``stds`` {state:
    (n,)} in SI units, NaN where no estimate was made; ``flags`` {state: (n,) int} the
    :class:`EstimateFlag` values (0 = valid); ``truth`` (n, 7) true states in
    ``layout.STATES`` order and ``flow_on`` (n,) bool, or both None for a bag without ground
    truth (rows without a truth message hold NaN and False); ``sync_counts`` the
    synchroniser's counts; ``settle_frames`` {state: frames after the flow starts whose
    windows still reach into still water}; ``experts`` {state: (n,) str}, with a mixture
    bundle the expert that answered each frame ('' where none did), else None;
    ``input_topics`` the input the frames came from ('frame' or 'sensors') and
    ``bad_frame_messages`` the messages on the frame topic that were no frame record
    (skipped, as the node does); ``frame_rate_hz`` the synchronised frames' rate from their
    stamps (NaN for fewer than two).
    """

    bag: str
    namespace: str
    stamp_ns: np.ndarray
    values: dict
    stds: dict
    flags: dict
    truth: np.ndarray
    flow_on: np.ndarray
    sync_counts: object
    settle_frames: dict
    experts: dict = None
    input_topics: str = 'sensors'
    bad_frame_messages: int = 0
    frame_rate_hz: float = math.nan

    @property
    def time_s(self):
        """Return the frames' time (s) since the first frame."""
        return (self.stamp_ns - self.stamp_ns[0]) * 1e-9 if len(self.stamp_ns) else \
            np.zeros(0)

    @property
    def has_truth(self):
        """Return True if the bag carries ground truth."""
        return self.truth is not None


class BagFrames:
    """
    The synchronised frames of an open bag, in stamp order, as the estimator node gets them.

    The input is the one ``settings.input_topics`` names when the bag holds it, else the
    other (``input_topics`` says which); the messages go through the node's
    :class:`FrameSynchronizer` with their log time as the receive clock. Iterating
    yields :class:`~lateral_line_estimator.estimation.frame_sync.SensorFrame` objects;
    meanwhile ``truth`` {log ns: states (7,)} and ``flow_on`` {log ns: bool} collect the
    ground truth (:meth:`truth_at` aligns it with the frames), ``bad_frame_messages``
    counts frame-topic messages that were no frame record, and ``sync`` holds the
    synchroniser (its counts).
    """

    def __init__(self, bag, settings=DEFAULTS):
        if not bag.inputs:
            raise ValueError(f'{bag.path}: no sensor frame in the bag')
        self._bag = bag
        self.input_topics = settings.input_topics if settings.input_topics in bag.inputs \
            else bag.inputs[0]
        self.sync = FrameSynchronizer(**settings.sync_options())
        self.truth, self.flow_on = {}, {}
        self.bad_frame_messages = 0

    def __iter__(self):
        """Yield the bag's frames, oldest first; the last ones once the bag is read."""
        sync = self.sync
        for message in self._bag.lateral_line_messages(self.input_topics):
            kind, log_ns = message[0], message[1]
            now_s = log_ns * 1e-9
            if kind == 'pressure':
                yield from sync.add_pressure(message[2], message[3], message[4], now_s)
            elif kind == 'imu':
                yield from sync.add_imu(message[2], message[3], message[4], now_s)
            elif kind == 'frame':
                yield from sync.add_frame(*message[2], now_s)
            elif kind == 'bad_frame':
                self.bad_frame_messages += 1
            elif kind == 'truth':
                self.truth[log_ns] = message[2]
            else:
                self.flow_on[log_ns] = message[2]
        yield from sync.poll(math.inf)

    def truth_at(self, stamps_ns):
        """
        Return ``(truth (n, 7), flow_on (n,))`` held at each of ``stamps_ns`` (n,).

        Each stamp gets the last message of each topic logged at or before it: the rig's
        set points hold until it says otherwise. Before a topic's first message, truth is
        NaN and ``flow_on`` False. Read the bag (iterate) first.
        """
        stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        truth = _held(self.truth, stamps_ns, np.full(len(STATES), np.nan))
        return truth.reshape(len(stamps_ns), len(STATES)), _held(self.flow_on, stamps_ns, False)


def _held(messages, stamps_ns, before_first):
    """Return, per stamp, the value of ``messages`` {log ns: value} last logged at or before it."""
    if not messages:
        return np.array([before_first] * len(stamps_ns))
    times = np.array(sorted(messages), dtype=np.int64)
    values = np.array([messages[time] for time in times.tolist()])
    index = np.searchsorted(times, stamps_ns, side='right') - 1
    held = values[np.maximum(index, 0)]
    held[index < 0] = before_first
    return held


def estimate_bag(bundle, bag_path, namespace=None, settings=DEFAULTS):
    """
    Run the estimator over a bag and return its :class:`BagEstimates`.

    ``namespace`` the robot namespace of the sensor topics (None: found from the
    names); ``settings`` the node's :class:`EstimatorSettings` (its ``states`` empty:
    all of the bundle's), as the estimator node would run with them.
    """
    estimator = OnlineEstimator(bundle, **settings.estimator_options())
    results, experts, frame_stamps_ns = [], [], []
    with BagReader(bag_path, namespace) as bag:
        frames = BagFrames(bag, settings)
        for frame in frames:
            frame_stamps_ns.append(frame.stamp_ns)
            result = estimator.update(frame)
            if result is None:  # averaged with the frames to come (a faster stream)
                continue
            results.append(result)
            experts.append([estimator.experts[state] or '' for state in estimator.states])
        resolved_namespace = bag.namespace
    stamps = np.array([result.stamp_ns for result in results], dtype=np.int64)
    chosen = estimator.states
    truth_rows, flow_rows = frames.truth_at(stamps) if frames.truth else (None, None)
    smoothing = estimator.settings.smoothing.window_samples(estimator.settings.rate_hz)
    return BagEstimates(
        bag=str(bag_path), namespace=resolved_namespace, stamp_ns=stamps,
        values={s: np.array([r.estimates[s].value for r in results]) for s in chosen},
        stds={s: np.array([r.estimates[s].std for r in results]) for s in chosen},
        flags={s: np.array([r.estimates[s].flags.value for r in results], dtype=int)
               for s in chosen},
        truth=truth_rows, flow_on=flow_rows, sync_counts=frames.sync.counts,
        settle_frames={s: smoothing + bundle.models[s].warmup_samples(
            estimator.settings.rate_hz) + estimator.aggregation_samples for s in chosen},
        experts=None if not bundle.is_mixture else dict(zip(
            chosen, np.array(experts, dtype=str).reshape(len(results), len(chosen)).T)),
        input_topics=frames.input_topics, bad_frame_messages=frames.bad_frame_messages,
        frame_rate_hz=_rate_hz(frame_stamps_ns))


def _rate_hz(stamps_ns):
    """Return the rate (Hz) of stamps (ns) in order, NaN for fewer than two or no span."""
    span_ns = stamps_ns[-1] - stamps_ns[0] if len(stamps_ns) > 1 else 0
    return (len(stamps_ns) - 1) / (span_ns * 1e-9) if span_ns > 0 else math.nan


def _since_flow_start(flow_on):
    """Return, per frame, the frames since the flow last started (-1 while it is off)."""
    count = np.full(len(flow_on), -1)
    running = -1
    for index, on in enumerate(flow_on):
        running = running + 1 if on else -1
        count[index] = running
    return count


def bag_metrics(estimates):
    """
    Return {state: metrics} over the usable frames of a bag with ground truth.

    Each entry holds ``mae``, ``r2``, ``n``, ``coverage_1std``, ``coverage_2std`` (the
    published stds against the errors) and ``mae_per_value`` (SI units; see
    :func:`metrics.regression_metrics`, NaN when no frame is usable) and ``excluded``:
    the frames left out as ``lead_in``, ``warm_up``, ``flagged`` and ``no_truth``; with a
    mixture bundle ``experts``, the share of the usable frames each expert answered.
    """
    if not estimates.has_truth:
        raise ValueError(f'{estimates.bag}: no ground truth to compare with')
    since_start = _since_flow_start(estimates.flow_on)
    results = {}
    for state, values in estimates.values.items():
        truth = estimates.truth[:, STATES.index(state)]
        flags = estimates.flags[state]
        lead_in = ~estimates.flow_on
        warm_up = ~lead_in & (((flags & WARM_UP_FLAGS.value) != 0)
                              | (since_start < estimates.settle_frames[state]))
        flagged = ~lead_in & ~warm_up & (flags != 0)
        no_truth = ~lead_in & ~warm_up & ~flagged & ~np.isfinite(truth)
        usable = ~(lead_in | warm_up | flagged | no_truth)
        if usable.any():
            metrics = regression_metrics(truth[usable], values[usable],
                                         std=estimates.stds[state][usable])
        else:
            metrics = {'mae': math.nan, 'r2': math.nan, 'n': 0, 'coverage_1std': math.nan,
                       'coverage_2std': math.nan, 'mae_per_value': []}
        metrics['excluded'] = {'lead_in': int(lead_in.sum()), 'warm_up': int(warm_up.sum()),
                               'flagged': int(flagged.sum()), 'no_truth': int(no_truth.sum())}
        if estimates.experts is not None and usable.any():
            names, counts = np.unique(estimates.experts[state][usable], return_counts=True)
            metrics['experts'] = {str(name): float(count / usable.sum())
                                  for name, count in zip(names, counts)}
        results[state] = metrics
    return results


def tare_frames_with_flow(estimates):
    """Return how many frames of the estimator's tare had the flow on (0 without truth)."""
    if not estimates.has_truth:
        return 0
    taring = np.zeros(len(estimates.stamp_ns), dtype=bool)
    for flags in estimates.flags.values():
        taring |= (flags & EstimateFlag.TARING.value) != 0
    return int((taring & estimates.flow_on).sum())


def wrong_rate_frames(estimates):
    """Return how many frames the estimator flagged ``WRONG_RATE`` (the bag's rate is off)."""
    wrong = np.zeros(len(estimates.stamp_ns), dtype=bool)
    for flags in estimates.flags.values():
        wrong |= (flags & EstimateFlag.WRONG_RATE.value) != 0
    return int(wrong.sum())


def write_estimates_csv(path, estimates):
    """
    Write one row per frame: time and stamp, each state's value, std and flags (SI).

    Columns: ``time_s,stamp_ns``, then ``<state>,<state>_std,<state>_flags`` per state,
    then (with ground truth) ``true_<state>`` for the seven states and ``flow_on``.
    Flags are :class:`EstimateFlag` values, 0 for a valid estimate; empty cells are NaN.
    With a mixture bundle, columns ``<state>_expert`` name the expert of each estimate.
    """
    columns = [estimates.time_s, estimates.stamp_ns]
    header = ['time_s', 'stamp_ns']
    for state in estimates.values:
        columns += [estimates.values[state], estimates.stds[state], estimates.flags[state]]
        header += [state, f'{state}_std', f'{state}_flags']
    if estimates.has_truth:
        columns += list(estimates.truth.T) + [estimates.flow_on.astype(int)]
        header += [f'true_{state}' for state in STATES] + ['flow_on']
    for state, experts in (estimates.experts or {}).items():
        columns.append(experts)
        header.append(f'{state}_expert')
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(','.join(header) + '\n')
        for row in zip(*columns):
            stream.write(','.join(_cell(x.item()) for x in row) + '\n')


def _cell(value):
    """Return one CSV cell: NaN empty, an expert's name as it is, a number exactly."""
    if isinstance(value, float) and math.isnan(value):
        return ''
    return value if isinstance(value, str) else repr(value)


def plot_estimates(out_dir, estimates):
    """
    Write ``<state>.png`` per state to ``out_dir``: estimate +- std band and truth over time.

    Values are in the state's report unit (deg, mm, Hz); the still-water lead-in is
    shaded. Return the paths written.
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    time_s = estimates.time_s
    paths = []
    for state, values in estimates.values.items():
        spec = STATE_SPECS[state]
        value = spec.to_report(values)
        std = spec.to_report(estimates.stds[state])
        figure, axes = pyplot.subplots(figsize=(10, 3.2))
        if estimates.has_truth:
            axes.fill_between(time_s, 0, 1, where=~estimates.flow_on, color='0.9',
                              transform=axes.get_xaxis_transform(), label='still water')
            axes.plot(time_s, spec.to_report(estimates.truth[:, STATES.index(state)]),
                      color='black', linewidth=1.2, label='truth')
        axes.fill_between(time_s, value - std, value + std, color='tab:blue', alpha=0.25,
                          linewidth=0, label='estimate $\\pm$ std')
        axes.plot(time_s, value, color='tab:blue', linewidth=0.8, label='estimate')
        axes.set_xlabel('time since the first frame [s]')
        axes.set_ylabel(f'{state} [{spec.report_unit}]')
        axes.set_title(f'{spec.description}: {Path(estimates.bag).name}')
        # Outside the axes: inside, it would hide part of a sweep.
        axes.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize='small')
        figure.tight_layout()
        path = out_dir / f'{state}.png'
        figure.savefig(path, dpi=110)
        pyplot.close(figure)
        paths.append(path)
    return paths


def json_safe(results):
    """Return {state: metrics} with undefined (NaN) metrics as None, for strict JSON."""
    return {state: {key: None if isinstance(value, float) and math.isnan(value) else value
                    for key, value in metrics.items()}
            for state, metrics in results.items()}


def evaluate_bag(bundle, bag_path, settings=DEFAULTS, namespace=None, out_dir=None):
    """
    Estimate a bag and score it; return ``(BagEstimates, {state: metrics})``.

    With ground truth the metrics are :func:`bag_metrics`; without, only each state's
    count of valid estimates (and ``out_dir`` is needed, or there is nothing to show).
    ``out_dir`` receives ``estimates.csv``, ``metrics.json`` and one ``<state>.png``.
    """
    with BagReader(bag_path, namespace) as bag:
        has_truth = absolute_topic(bag.namespace, GROUND_TRUTH_TOPIC) in bag.topics
    if not has_truth and out_dir is None:
        raise ValueError(f'{bag_path} has no ground truth: give --out DIR to export the '
                         'estimates (CSV)')
    estimates = estimate_bag(bundle, bag_path, namespace=namespace, settings=settings)
    if not len(estimates.stamp_ns):
        raise ValueError(f'{bag_path}: no sensor frame in the bag')
    if estimates.has_truth:
        results = bag_metrics(estimates)
    else:
        results = {state: {'mae': math.nan, 'r2': math.nan, 'n': 0,
                           'valid_estimates': int((flags == 0).sum())}
                   for state, flags in estimates.flags.items()}
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        write_estimates_csv(out_dir / 'estimates.csv', estimates)
        plot_estimates(out_dir, estimates)
        (out_dir / 'metrics.json').write_text(json.dumps(json_safe(results), indent=1) + '\n')
    return estimates, results
