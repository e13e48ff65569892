"""
``lateral-line bench``: the estimator's speed, agreement with scikit-learn and memory.

In one process and one run, on the bundle given: the time of one full
:meth:`OnlineEstimator.update` (every state of the bundle) with the package's forest
evaluator and with scikit-learn's ``predict`` on forests rebuilt exactly from the bundle's
arrays (:func:`offline.sklearn_forest.to_sklearn`), medians over many updates of a simulated
stream; their ratio; the largest absolute difference between the two evaluators'
per-sample predictions; the bundle's load time; the process's resident memory after
loading and running the package path. Single thread (BLAS and OpenMP pools limited to
one). ``--aggregation-study`` instead measures, on simulated recordings, the error of
each aggregation of the per-sample predictions (none, median, mean over K samples)
and its delay after a step, which is how the default aggregation was chosen.
"""

import json
from pathlib import Path
import sys

from lateral_line_estimator.layout import STATE_SPECS
from lateral_line_estimator.offline.estimator_bench import (aggregation_study, bench, JSON_KEYS,
                                                            SKLEARN_NOTE)


def register(subparsers):
    """Add the ``bench`` subcommand."""
    parser = subparsers.add_parser(
        'bench', help='time one estimator update: package evaluator vs scikit-learn',
        description=__doc__.strip().splitlines()[1])
    parser.add_argument('--models', required=True, type=Path, help='model bundle directory')
    parser.add_argument('--updates', type=int, default=200,
                        help='timed updates per evaluator (medians are reported)')
    parser.add_argument('--seed', type=int, default=0, help='simulator seed')
    parser.add_argument('--json', action='store_true',
                        help=f'print one JSON object with the keys {", ".join(JSON_KEYS)}')
    parser.add_argument('--aggregation-study', action='store_true',
                        help='measure the error and step delay of each aggregation instead')
    parser.add_argument('--study-seconds', type=float, default=20.0,
                        help='flow time per simulated recording of the aggregation study, s')
    parser.set_defaults(func=run)


def _print_study(rows):
    print('| state | aggregation | K | MAE | delay after a step, s |')
    print('|---|---|---|---|---|')
    for row in rows:
        spec = STATE_SPECS[row['state']]
        print(f"| {row['state']} | {row['aggregation']} | {row['samples']} | "
              f"{spec.to_report(row['mae']):.3g} {spec.report_unit} | "
              f"{'n/a' if row['delay_s'] is None else format(row['delay_s'], '.2f')} |")


def run(args):
    """Run the bench (or the aggregation study) and print its figures."""
    from threadpoolctl import threadpool_limits
    if args.updates < 1:
        raise ValueError(f'--updates must be >= 1, got {args.updates}')
    with threadpool_limits(limits=1):
        if args.aggregation_study:
            rows = aggregation_study(args.models, seed=args.seed, seconds=args.study_seconds)
            if args.json:
                print(json.dumps({'aggregation_study': rows}))
            else:
                _print_study(rows)
            return 0
        figures, description = bench(args.models, updates=args.updates, seed=args.seed)
    if args.json:
        print(f'{description}; {SKLEARN_NOTE}', file=sys.stderr)
        print(json.dumps({key: figures[key] for key in JSON_KEYS}))
        return 0
    print(description)
    print(f"bundle load:                       {figures['load_s']:.3f} s")
    print(f"update, package evaluator:         {figures['update_ms']:.3f} ms (median)")
    print(f"update, scikit-learn predict:      {figures['sklearn_update_ms']:.3f} ms (median; "
          f'{SKLEARN_NOTE})')
    print(f"speedup:                           {figures['speedup']:.1f}x")
    print(f"max |package - scikit-learn|:      {figures['max_abs_diff']:.3g} (state units)")
    print(f"resident memory:                   {figures['rss_mb']:.1f} MB")
    return 0
