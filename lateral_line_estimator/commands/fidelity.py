"""
``lateral-line fidelity``: compare a dataset's sensor sensitivities with the flume study's.

Reads the study CSVs ``DATA/<state>.csv`` (simulated, or one's own flume recordings in
the same format), computes C1 and C2 per sensor and experiment and compares them with
the study's measured table (``analysis/study_sensitivity.json``): Spearman rho of C2
over the sensors, C2 ratio per sensor, P0's C2 and range. docs/simulator.md explains
the numbers and the goals.
"""

import json
from pathlib import Path
import sys

from lateral_line_estimator.analysis.fidelity import fidelity, format_table
from lateral_line_estimator.layout import SENSORS


def register(subparsers):
    """Add the ``fidelity`` subcommand."""
    parser = subparsers.add_parser(
        'fidelity', help="compare a dataset's C1/C2 sensitivities with the flume study's",
        description='C1 and C2 per sensor and experiment of the study CSVs in DATA, compared '
                    "with the study's measured table: Spearman rho of C2 over the nine "
                    'sensors, C2 ratio data/study per sensor, P0 C2 and range; the summary '
                    'says which fidelity goals are met. Missing experiments are skipped.')
    parser.add_argument('--data', required=True, type=Path, metavar='DIR',
                        help='dataset directory holding <state>.csv study files')
    parser.add_argument('--json', action='store_true',
                        help='print the comparison as JSON instead of the text table')
    parser.add_argument('--out', type=Path, metavar='DIR',
                        help='also write DIR/fidelity.json and one PNG per experiment '
                             '(C2 per sensor, data against study)')
    parser.set_defaults(func=run)


def write_figures(report, directory):
    """Write ``fidelity_<exp>.png`` per experiment: C2 data and study, bars side by side."""
    from matplotlib.figure import Figure
    import numpy as np

    paths = []
    positions = np.arange(len(SENSORS))
    for name, entry in report['experiments'].items():
        figure = Figure(figsize=(7, 3.5))
        axes = figure.subplots()
        axes.bar(positions - 0.2, list(entry['c2_pa']['data'].values()), 0.4, label='data')
        axes.bar(positions + 0.2, list(entry['c2_pa']['study'].values()), 0.4,
                 label='study (measured)')
        axes.set_xticks(positions, SENSORS)
        axes.set_ylabel('C2 (Pa)')
        axes.set_title(f'{name}: Spearman rho {entry["rho"]:.2f}, '
                       f'median ratio {entry["median_ratio"]:.2f}')
        axes.legend()
        figure.tight_layout()
        path = directory / f'fidelity_{name}.png'
        figure.savefig(path, dpi=100)
        paths.append(path)
    return paths


def run(args):
    """Compare and print; return the exit code (1 when DATA holds no experiment)."""
    if not args.data.is_dir():
        raise ValueError(f'{args.data}: not a directory')
    report = fidelity(args.data)
    if report['missing']:
        print(f'skipped (no file in {args.data}): {", ".join(report["missing"])}',
              file=sys.stderr)
    text = json.dumps(report, indent=1)
    print(text if args.json else format_table(report))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'fidelity.json').write_text(text + '\n', encoding='utf-8')
        write_figures(report, args.out)
    return 0
