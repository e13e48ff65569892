"""
Offline evaluation of a model bundle on a bag: the estimator node's code path, no ROS.

The bag's sensor messages go, in log order, through the node's
:class:`~lateral_line_estimator.frame_sync.FrameSynchronizer` (with the log time as the
receive clock) into :class:`~lateral_line_estimator.estimator.OnlineEstimator` with the
node's default settings, so the estimates equal those the ``estimator`` node publishes
when the bag is replayed into it (test_bag_replay.py checks it). ``lateral-line evaluate
--bag`` takes the node's parameters from the ``/**/estimator`` section of
config/params.yaml, the file the launch file gives the node.

Ground truth (``ground_truth/relative_states``, ``ground_truth/flow_on``; optional)
belongs to the frame whose stamp equals its log time. Metrics leave out, and count:
the still-water lead-in (``flow_on`` false); the warm-up, i.e. frames whose estimate is
taring, not tared or warming up, and the first frames after the flow starts whose
smoothing, feature and aggregation windows still reach into still water; frames the
estimator flags otherwise (sensor missing, features out of the training range); and
frames without truth. Metrics come from :func:`evaluation.regression_metrics`.
"""

from dataclasses import dataclass
import math
from pathlib import Path

from lateral_line_estimator.bagio import absolute_topic, BagReader, GROUND_TRUTH_TOPIC
from lateral_line_estimator.estimator import (EstimateFlag, OnlineEstimator,
                                              options_from_parameters)
from lateral_line_estimator.evaluation import regression_metrics
from lateral_line_estimator.frame_sync import FrameSynchronizer
from lateral_line_estimator.layout import STATE_SPECS, STATES
import numpy as np
import yaml

PACKAGE = 'lateral_line_estimator'

#: Flags of an estimate that is not ready yet (as opposed to one that is flagged).
WARM_UP_FLAGS = EstimateFlag.NOT_TARED | EstimateFlag.TARING | EstimateFlag.WARMING_UP


@dataclass(frozen=True)
class BagEstimates:
    """
    The estimator's output over a bag, one row per synchronised frame.

    ``stamp_ns`` (n,) frame stamps; ``values``/``stds`` {state: (n,)} in SI units, NaN
    where no estimate was made; ``flags`` {state: (n,) int} the :class:`EstimateFlag`
    values (0 = valid); ``truth`` (n, 7) true states in ``layout.STATES`` order and
    ``flow_on`` (n,) bool, or both None for a bag without ground truth (rows without a
    truth message hold NaN and False); ``sync_counts`` the synchroniser's counts;
    ``settle_frames`` {state: frames after the flow starts whose windows still reach
    into still water}.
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

    @property
    def time_s(self):
        """Return the frames' time (s) since the first frame."""
        return (self.stamp_ns - self.stamp_ns[0]) * 1e-9 if len(self.stamp_ns) else \
            np.zeros(0)

    @property
    def has_truth(self):
        """Return True if the bag carries ground truth."""
        return self.truth is not None


def default_params_file():
    """Return the package's config/params.yaml: installed share, else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE)) / 'config' / 'params.yaml'
    except (ImportError, LookupError, OSError):
        # No ament index (a venv without a ROS environment, or the package not installed).
        return Path(__file__).resolve().parents[1] / 'config' / 'params.yaml'


def estimator_parameters(path=None):
    """
    Return the estimator node's parameters (``/**/estimator`` section) of a params YAML.

    ``path`` defaults to :func:`default_params_file`, the file the launch file passes to
    the node; a missing section gives {} (the node's declared defaults).
    """
    path = Path(path) if path is not None else default_params_file()
    with open(path, encoding='utf-8') as stream:
        data = yaml.safe_load(stream) or {}
    section = data.get('/**/estimator', data.get('estimator', {})) or {}
    return dict(section.get('ros__parameters', {}) or {})


def estimator_options(parameters):
    """
    Return (OnlineEstimator keyword arguments, FrameSynchronizer arguments) of node parameters.

    The estimator's arguments are the node's own translation,
    :func:`estimator.options_from_parameters`, without ``states``: those are the
    evaluated bundle's (``lateral-line evaluate --states``). Parameters not given keep
    the defaults.
    """
    options = options_from_parameters(parameters)
    options.pop('states', None)
    sync = {key: parameters[key] for key in ('sync_timeout_s', 'sync_hold_frames')
            if key in parameters}
    return options, sync


def estimate_bag(bundle, bag_path, namespace=None, states=None, sync_timeout_s=0.1,
                 sync_hold_frames=5, **options):
    """
    Run the estimator over a bag and return its :class:`BagEstimates`.

    ``namespace`` the robot namespace of the sensor topics (None: found from the
    names); ``states`` the states to estimate (default: all of the bundle's);
    ``sync_timeout_s``/``sync_hold_frames`` (the node's ``sync_*`` parameters) and
    ``options`` (keyword arguments of :class:`OnlineEstimator`, see
    :func:`estimator_options`) keep their defaults when not given.
    """
    estimator = OnlineEstimator(bundle, states=states, **options)
    sync = FrameSynchronizer(sync_timeout_s, sync_hold_frames)
    results, truth, flow_on = [], {}, {}

    def consume(ready):
        results.extend(estimator.update(frame) for frame in ready)

    with BagReader(bag_path, namespace) as bag:
        resolved_namespace = bag.namespace
        for message in bag.lateral_line_messages():
            kind, log_ns = message[0], message[1]
            now_s = log_ns * 1e-9
            if kind == 'pressure':
                consume(sync.add_pressure(message[2], message[3], message[4], now_s))
            elif kind == 'imu':
                consume(sync.add_imu(message[2], message[3], message[4], now_s))
            elif kind == 'truth':
                truth[log_ns] = message[2]
            else:
                flow_on[log_ns] = message[2]
    consume(sync.poll(math.inf))
    stamps = np.array([result.stamp_ns for result in results], dtype=np.int64)
    chosen = estimator.states
    truth_rows = flow_rows = None
    if truth:
        missing = np.full(len(STATES), np.nan)
        truth_rows = np.array([truth.get(int(stamp), missing) for stamp in stamps])
        truth_rows = truth_rows.reshape(len(stamps), len(STATES))
        flow_rows = np.array([flow_on.get(int(stamp), False) for stamp in stamps], dtype=bool)
    smoothing = estimator.settings.smoothing.window_samples(estimator.settings.rate_hz)
    return BagEstimates(
        bag=str(bag_path), namespace=resolved_namespace, stamp_ns=stamps,
        values={s: np.array([r.estimates[s].value for r in results]) for s in chosen},
        stds={s: np.array([r.estimates[s].std for r in results]) for s in chosen},
        flags={s: np.array([r.estimates[s].flags.value for r in results], dtype=int)
               for s in chosen},
        truth=truth_rows, flow_on=flow_rows, sync_counts=sync.counts,
        settle_frames={s: smoothing + bundle.models[s].features.warmup_samples(
            estimator.settings.rate_hz) + estimator.aggregation_samples for s in chosen})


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

    Each entry holds ``mae``, ``r2``, ``n`` and ``mae_per_value`` (SI units; see
    :func:`evaluation.regression_metrics`, NaN when no frame is usable) and ``excluded``:
    the frames left out as ``lead_in``, ``warm_up``, ``flagged`` and ``no_truth``.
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
            metrics = regression_metrics(truth[usable], values[usable])
        else:
            metrics = {'mae': math.nan, 'r2': math.nan, 'n': 0, 'mae_per_value': []}
        metrics['excluded'] = {'lead_in': int(lead_in.sum()), 'warm_up': int(warm_up.sum()),
                               'flagged': int(flagged.sum()), 'no_truth': int(no_truth.sum())}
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


def write_estimates_csv(path, estimates):
    """
    Write one row per frame: time and stamp, each state's value, std and flags (SI).

    Columns: ``time_s,stamp_ns``, then ``<state>,<state>_std,<state>_flags`` per state,
    then (with ground truth) ``true_<state>`` for the seven states and ``flow_on``.
    Flags are :class:`EstimateFlag` values, 0 for a valid estimate; empty cells are NaN.
    """
    columns = [estimates.time_s, estimates.stamp_ns]
    header = ['time_s', 'stamp_ns']
    for state in estimates.values:
        columns += [estimates.values[state], estimates.stds[state], estimates.flags[state]]
        header += [state, f'{state}_std', f'{state}_flags']
    if estimates.has_truth:
        columns += list(estimates.truth.T) + [estimates.flow_on.astype(int)]
        header += [f'true_{state}' for state in STATES] + ['flow_on']
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(','.join(header) + '\n')
        for row in zip(*columns):
            stream.write(','.join('' if isinstance(v, float) and math.isnan(v) else repr(v)
                                  for v in (x.item() for x in row)) + '\n')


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


def add_bag_options(parser):
    """Add the options of ``lateral-line evaluate --bag`` besides ``--bag`` itself."""
    parser.add_argument('--out', type=Path,
                        help='with --bag: write estimates.csv, metrics.json and one '
                             '<state>.png per state here (needed for a bag without truth)')
    parser.add_argument('--params', type=Path,
                        help='with --bag: YAML whose /**/estimator section sets the '
                             "estimator's parameters (default: the package's "
                             'config/params.yaml, as the launch file)')
    parser.add_argument('--namespace',
                        help="with --bag: namespace of the bag's sensor topics "
                             '(default: found from the topic names)')


def _json_safe(results):
    """Return {state: metrics} with undefined (NaN) metrics as None, for strict JSON."""
    return {state: {key: None if isinstance(value, float) and math.isnan(value) else value
                    for key, value in metrics.items()}
            for state, metrics in results.items()}


def _print_report(estimates, results, bundle, out):
    counts = estimates.sync_counts
    print(f'{estimates.bag} (namespace {estimates.namespace or "/"}): '
          f'{len(estimates.stamp_ns)} frames ({counts.complete} complete, {counts.partial} '
          f'partial, {counts.dropped} dropped)', file=out)
    if bundle.simulated:
        print('models trained on simulated data', file=out)
    if not estimates.has_truth:
        print('no ground truth in the bag: estimates only', file=out)
        for state, flags in estimates.flags.items():
            print(f'{state:6} {int((flags == 0).sum()):7d} valid estimates', file=out)
        return
    print(f'{"state":6} {"n":>7} {"R^2":>7} {"MAE":>10}  left out (lead-in, warm-up, '
          'flagged, no truth)  MAE per true value', file=out)
    for state, metrics in results.items():
        spec = STATE_SPECS[state]
        excluded = metrics['excluded']
        per_value = ', '.join(f'{spec.to_report(value):g}: {spec.to_report(mae):.3g}'
                              for value, mae in metrics['mae_per_value'])
        print(f'{state:6} {metrics["n"]:7d} {metrics["r2"]:7.3f} '
              f'{spec.to_report(metrics["mae"]):7.3g} {spec.report_unit:3}  '
              f'{excluded["lead_in"]}, {excluded["warm_up"]}, {excluded["flagged"]}, '
              f'{excluded["no_truth"]}  [{spec.report_unit}] {per_value}', file=out)


def evaluate_bag_command(bundle, args, out=None):
    """
    Run ``lateral-line evaluate --bag``: estimate, report, and write the files of ``--out``.

    Prints a table, or with ``args.json`` one JSON object keyed by state (``mae``,
    ``r2``, ``n`` in SI units, ``mae_per_value``, ``excluded``); returns the exit code.
    """
    import json
    import sys
    out = out or sys.stdout
    with BagReader(args.bag, args.namespace) as bag:
        has_truth = absolute_topic(bag.namespace, GROUND_TRUTH_TOPIC) in bag.topics
    if not has_truth and args.out is None:
        raise ValueError(f'{args.bag} has no ground truth: give --out DIR to export the '
                         'estimates (CSV)')
    options, sync = estimator_options(estimator_parameters(args.params))
    estimates = estimate_bag(bundle, args.bag, namespace=args.namespace, **sync, **options)
    if not len(estimates.stamp_ns):
        raise ValueError(f'{args.bag}: no sensor frame in the bag')
    disturbed = tare_frames_with_flow(estimates)
    if disturbed:
        print(f'warning: {disturbed} frames of the tare had the flow on (the still-water '
              'lead-in is shorter than the tare): every estimate is biased; record a longer '
              'lead-in', file=sys.stderr)
    if estimates.has_truth:
        results = bag_metrics(estimates)
    else:
        results = {state: {'mae': math.nan, 'r2': math.nan, 'n': 0,
                           'valid_estimates': int((flags == 0).sum())}
                   for state, flags in estimates.flags.items()}
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        write_estimates_csv(args.out / 'estimates.csv', estimates)
        plot_estimates(args.out, estimates)
        (args.out / 'metrics.json').write_text(
            json.dumps(_json_safe(results), indent=1) + '\n')
    if args.json:
        json.dump(_json_safe(results), out)
        out.write('\n')
    else:
        _print_report(estimates, results, bundle, out)
        if args.out is not None:
            print(f'wrote {args.out}/estimates.csv, metrics.json and '
                  f'{", ".join(f"{state}.png" for state in results)}', file=out)
    return 0
