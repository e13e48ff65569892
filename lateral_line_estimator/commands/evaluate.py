"""
``lateral-line evaluate``: apply a model bundle to dataset CSVs and report its accuracy.

Each state's model is applied to its experiment's file ``DATA/<state>.csv``; where that
file is missing and ``DATA/joint.csv`` exists, to the joint-protocol file instead.
Metrics are in SI units (m, rad, Hz).
"""

import json
from pathlib import Path
import sys

from lateral_line_estimator.bag_evaluation import add_bag_options, evaluate_bag_command
from lateral_line_estimator.bundle import load_bundle
from lateral_line_estimator.evaluation import check_same_pretreatment, evaluate_model
from lateral_line_estimator.layout import STATE_SPECS, STATES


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
    add_bag_options(parser)
    parser.add_argument('--states', nargs='+', choices=STATES, metavar='STATE',
                        help=f'states to evaluate (default: all the bundle has; {STATES})')
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object keyed by state (mae, r2, n in SI units)')
    parser.set_defaults(func=run)


def evaluate_directory(bundle, data_dir):
    """Return ``{state: metrics + 'file'}`` of every model with data in ``data_dir``."""
    from lateral_line_estimator.datasets import read_dataset
    data_dir = Path(data_dir)
    joint = data_dir / 'joint.csv'
    cache = {}
    results = {}
    for state, model in bundle.models.items():
        path = data_dir / f'{state}.csv'
        if not path.exists():
            path = joint
        if not path.exists():
            continue
        if path not in cache:
            cache[path] = read_dataset(path)
            check_same_pretreatment(bundle.pretreatment, cache[path].metadata, path)
        dataset = cache[path]
        results[state] = {**evaluate_model(model, dataset, bundle.pretreatment.rate_hz),
                          'file': path.name}
    if not results:
        raise ValueError(f'{data_dir}: no <state>.csv or joint.csv for the states '
                         f'{list(bundle.models)}')
    return results


def _print_table(results, out):
    print(f'{"state":6} {"file":12} {"n":>7} {"R^2":>7} {"MAE":>10}  MAE per true value',
          file=out)
    for state, metrics in results.items():
        spec = STATE_SPECS[state]
        per_value = ', '.join(f'{spec.to_report(value):g}: {spec.to_report(mae):.3g}'
                              for value, mae in metrics.get('mae_per_value', ()))
        print(f'{state:6} {metrics["file"]:12} {metrics["n"]:7d} {metrics["r2"]:7.3f} '
              f'{spec.to_report(metrics["mae"]):7.3g} {spec.report_unit:3}  '
              f'[{spec.report_unit}] {per_value}', file=out)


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
