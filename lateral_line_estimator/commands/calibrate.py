"""
``lateral-line calibrate``: fit a bundle's standard deviations on held-out recordings.

``train`` calibrates each state's std on its grouped cross-validation. Recordings the
bundle never saw calibrate it more honestly, and a researcher can calibrate a bundle on
their own flume's recordings without training again: for every state with data in
``--data`` (``<state>.csv``, else ``joint.csv``, as ``evaluate`` finds them) this fits
the scale and floor of ``offline.uncertainty`` on the errors and tree spreads there and
writes the bundle, forests unchanged, to ``--out``.
"""

import dataclasses
from pathlib import Path

from lateral_line_estimator.estimation.bundle import load_bundle
from lateral_line_estimator.layout import STATE_SPECS
from lateral_line_estimator.offline.bundle_writer import write_bundle
from lateral_line_estimator.offline.samples import (bundle_datasets, dataset_features,
                                                    state_values)
from lateral_line_estimator.offline.uncertainty import fit_std_calibration
import numpy as np


def register(subparsers):
    """Add the ``calibrate`` subcommand."""
    parser = subparsers.add_parser(
        'calibrate', help="fit a bundle's standard deviations on held-out recordings",
        description=__doc__.strip().splitlines()[1])
    parser.add_argument('--models', required=True, type=Path, help='model bundle directory')
    parser.add_argument('--data', required=True, type=Path,
                        help='held-out dataset directory (<state>.csv files and/or '
                             'joint.csv, pretreatment.json): recordings the bundle never saw')
    parser.add_argument('--out', required=True, type=Path,
                        help='directory of the calibrated bundle (may be --models with '
                             '--force)')
    parser.add_argument('--force', action='store_true',
                        help='replace a non-empty --out whole')
    parser.set_defaults(func=run)


def calibrated_models(bundle, data_dir):
    """Return the bundle's models, each state with data recalibrated on them."""
    models = dict(bundle.models)
    for state, (model, dataset) in bundle_datasets(bundle, data_dir).items():
        features = dataset_features(dataset, model.features, bundle.pretreatment.rate_hz)
        keep = np.isfinite(features).all(axis=1)
        mean, tree_std = model.forest.predict_with_std(features[keep])
        errors = mean - state_values(dataset, state)[keep]
        calibration, record = fit_std_calibration(
            errors, tree_std, fitted_on=f'held-out recordings ({Path(data_dir).name}/'
                                        f'{dataset.path.name})')
        models[state] = dataclasses.replace(model, uncertainty=calibration,
                                            uncertainty_fit=record)
    return models


def run(args):
    """Calibrate and write the bundle; return the exit code."""
    bundle = load_bundle(args.models, mixture=False)
    models = calibrated_models(bundle, args.data)
    write_bundle(args.out, models, bundle.pretreatment, bundle.manifest['dataset'],
                 replace=args.force)
    for state, model in models.items():
        fit = model.uncertainty_fit
        if 'coverage_1std' not in fit:
            continue
        spec = STATE_SPECS[state]
        print(f'{state:6} std_scale {model.uncertainty.scale:.3g}, std_floor '
              f'{spec.to_report(model.uncertainty.floor):.3g} {spec.report_unit}: '
              f'{fit["coverage_1std"]:.2f} within 1 std, {fit["coverage_2std"]:.2f} within 2 '
              f'({fit["rows"]} rows)')
    print(f'wrote {args.out}/manifest.json')
    return 0
