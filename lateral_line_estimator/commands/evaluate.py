"""
``lateral-line evaluate``: apply a model bundle to dataset CSVs and report its accuracy.

Each state's model is applied to its experiment's file ``DATA/<state>.csv``; where that
file is missing and ``DATA/joint.csv`` exists, to the joint-protocol file instead.
Metrics are in SI units (m, rad, Hz). Beside MAE and R^2 it reports, per state, the
shares of samples whose error lies within one and within two of the published standard
deviations (``coverage_1std``, ``coverage_2std``): near 0.68 and 0.95 when the stds
mean what they say; and the share of samples the estimator would not flag
``OUT_OF_RANGE`` (``in_range``: every feature within its training range widened by the
estimator's default ``range_margin``).
"""

import json
from pathlib import Path
import sys

from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.estimation.settings import read_params_file
from lateral_line_estimator.frame_record import FRAME_TOPIC
from lateral_line_estimator.layout import STATE_SPECS, STATES
from lateral_line_estimator.offline.bag_evaluation import (evaluate_bag, json_safe,
                                                           tare_frames_with_flow,
                                                           wrong_rate_frames)
from lateral_line_estimator.offline.metrics import evaluate_model, FeatureCache
from lateral_line_estimator.offline.samples import bundle_datasets
from lateral_line_estimator.paths import default_params_file


def register(subparsers):
    """Add the ``evaluate`` subcommand."""
    parser = subparsers.add_parser(
        'evaluate', help='apply a model bundle to dataset CSVs: MAE, R^2, n per state',
        description=__doc__.strip().splitlines()[1])
    parser.add_argument('--models', required=True, type=Path, help='model bundle directory')
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--data', type=Path,
                        help='dataset directory (<state>.csv files and/or joint.csv, '
                             'pretreatment.json)')
    source.add_argument('--bag', type=Path,
                        help='rosbag2 bag: run the online estimator over it (docs/bags.md)')
    _add_bag_options(parser)
    parser.add_argument('--states', nargs='+', choices=STATES, metavar='STATE',
                        help=f'states to evaluate (default: all the bundle has; {STATES})')
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object keyed by state (mae, r2, n in SI units, '
                             'coverage_1std, coverage_2std, in_range)')
    parser.set_defaults(func=run)


def _add_bag_options(parser):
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


def evaluate_directory(bundle, data_dir):
    """Return ``{state: metrics + 'file'}`` of every model with data in ``data_dir``."""
    rate_hz = bundle.pretreatment.rate_hz
    caches = {}
    results = {}
    for state, (model, dataset) in bundle_datasets(bundle, data_dir).items():
        cache = caches.setdefault(dataset.path, FeatureCache(dataset, rate_hz))
        results[state] = {**evaluate_model(model, dataset, rate_hz, features_of=cache),
                          'file': dataset.path.name}
    return results


def _print_table(results, out):
    print(f'{"state":6} {"file":12} {"n":>7} {"R^2":>7} {"MAE":>10} {COVERAGE_HEADER} '
          f'{"in range":>8}  MAE per true value', file=out)
    for state, metrics in results.items():
        spec = STATE_SPECS[state]
        per_value = ', '.join(f'{spec.to_report(value):g}: {spec.to_report(mae):.3g}'
                              for value, mae in metrics.get('mae_per_value', ()))
        print(f'{state:6} {metrics["file"]:12} {metrics["n"]:7d} {metrics["r2"]:7.3f} '
              f'{spec.to_report(metrics["mae"]):7.3g} {spec.report_unit:3} '
              f'{_coverage_columns(metrics)} {metrics["in_range"]:8.3f}  [{spec.report_unit}] '
              f'{per_value}{_expert_shares(metrics)}', file=out)


def _expert_shares(metrics):
    """Return, for a mixture bundle, which expert answered how many of the rows."""
    return ''.join(f'  {name or "none"} {100 * share:.0f} %'
                   for name, share in metrics.get('experts', {}).items())


#: Header of the coverage columns: the shares of |error| within 1 and 2 published stds.
COVERAGE_HEADER = f'{"<=1std":>6} {"<=2std":>6}'


def _coverage_columns(metrics):
    return f'{metrics["coverage_1std"]:6.2f} {metrics["coverage_2std"]:6.2f}'


def _print_report(estimates, results, bundle, out):
    counts = estimates.sync_counts
    source = FRAME_TOPIC if estimates.input_topics == 'frame' else 'the per-sensor topics'
    bad = (f', {estimates.bad_frame_messages} frame messages skipped'
           if estimates.bad_frame_messages else '')
    print(f'{estimates.bag} (namespace {estimates.namespace or "/"}): '
          f'{len(estimates.stamp_ns)} frames from {source} ({counts.complete} complete, '
          f'{counts.partial} partial, {counts.dropped} dropped{bad})', file=out)
    if bundle.simulated:
        print('models trained on simulated data', file=out)
    if not estimates.has_truth:
        print('no ground truth in the bag: estimates only', file=out)
        for state, flags in estimates.flags.items():
            print(f'{state:6} {int((flags == 0).sum()):7d} valid estimates', file=out)
        return
    print(f'{"state":6} {"n":>7} {"R^2":>7} {"MAE":>10} {COVERAGE_HEADER}  left out '
          '(lead-in, warm-up, flagged, no truth)  MAE per true value', file=out)
    for state, metrics in results.items():
        spec = STATE_SPECS[state]
        excluded = metrics['excluded']
        per_value = ', '.join(f'{spec.to_report(value):g}: {spec.to_report(mae):.3g}'
                              for value, mae in metrics['mae_per_value'])
        print(f'{state:6} {metrics["n"]:7d} {metrics["r2"]:7.3f} '
              f'{spec.to_report(metrics["mae"]):7.3g} {spec.report_unit:3} '
              f'{_coverage_columns(metrics)}  {excluded["lead_in"]}, {excluded["warm_up"]}, '
              f'{excluded["flagged"]}, {excluded["no_truth"]}  [{spec.report_unit}] '
              f'{per_value}{_expert_shares(metrics)}', file=out)


def evaluate_bag_command(bundle, args):
    """
    Run ``evaluate --bag``: estimate, report, and write the files of ``--out``.

    Prints a table, or with ``--json`` one JSON object keyed by state (``mae``, ``r2``,
    ``n`` in SI units, ``mae_per_value``, ``excluded``); returns the exit code.
    """
    settings = read_params_file(args.params or default_params_file()).with_states(args.states)
    estimates, results = evaluate_bag(bundle, args.bag, settings, args.namespace, args.out)
    disturbed = tare_frames_with_flow(estimates)
    if disturbed:
        print(f'warning: {disturbed} frames of the tare had the flow on (the still-water '
              'lead-in is shorter than the tare): every estimate is biased; record a longer '
              'lead-in', file=sys.stderr)
    wrong_rate = wrong_rate_frames(estimates)
    if wrong_rate:
        print(f'warning: {wrong_rate} frames flagged WRONG_RATE: the bag holds '
              f'{estimates.frame_rate_hz:.1f} frames/s, the bundle was trained at '
              f'{bundle.pretreatment.rate_hz:g} Hz (a whole multiple of it would be '
              'averaged to it)', file=sys.stderr)
    if args.json:
        json.dump(json_safe(results), sys.stdout)
        sys.stdout.write('\n')
    else:
        _print_report(estimates, results, bundle, sys.stdout)
        if args.out is not None:
            print(f'wrote {args.out}/estimates.csv, metrics.json and '
                  f'{", ".join(f"{state}.png" for state in results)}')
    return 0


def run(args):
    """Evaluate the bundle; print a table or, with ``--json``, one JSON object."""
    bundle = load_bundle(args.models, states=args.states)
    if args.bag is not None:
        return evaluate_bag_command(bundle, args)
    results = evaluate_directory(bundle, args.data)
    if args.json:
        json.dump(results, sys.stdout)
        sys.stdout.write('\n')
    else:
        if bundle.simulated:
            print('models trained on simulated data', file=sys.stdout)
        _print_table(results, sys.stdout)
    return 0
