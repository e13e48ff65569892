"""
How well d can be estimated from windows of the d experiment's HPVs, at best.

The vertical distance d reaches the skin in two ways only: the wake's oscillation
weakens with |d| (the vortex segments' finite span), and the flume's velocity profile
changes the mean pressure with the follower's height (the sign of d). This script
measures what those two signals allow, separately from the shipped forests: per window
it takes three of the ``pooled`` features over all nine sensors (the nose's mean and RMS
HPV, the mean over the eight flank sensors; Pa), trains on one dataset (typically many
more recordings per value than the study's five) and scores on others (R^2 on every
window):

- ``extra trees``: 200 extremely randomised trees, at least 20 samples per leaf;
- ``Gaussian Bayes``: quadratic discriminant analysis over the grid values, estimate =
  posterior mean, which is the least-squares optimum when the features are Gaussian
  per value (the bound this script is for).

Usage (docs/analysis.md, "Why d stays below 0.95")::

    lateral-line simulate --experiment d --recordings 40 --seed 11 --imu --out /tmp/d40
    python tools/d_information_limit.py --train /tmp/d40 --test out/study out/study_s2
"""

import argparse
from pathlib import Path

from lateral_line_estimator.estimation.features import FeatureSpec
from lateral_line_estimator.layout import SENSORS
from lateral_line_estimator.offline.datasets import read_dataset
from lateral_line_estimator.offline.samples import dataset_features, dataset_rate_hz, state_values
import numpy as np
from sklearn.discriminant_analysis import QuadraticDiscriminantAnalysis
from sklearn.ensemble import ExtraTreesRegressor
from sklearn.metrics import r2_score

#: The ``pooled`` features that carry d: the nose's mean and RMS, the flanks' mean.
_COLUMNS = ('P0_mean', 'P0_rms', 'flank_mean')


def window_features(directory, window_s, stride):
    """Return (features (n, 3), d (n,) m) of every ``stride``-th full window of d.csv."""
    dataset = read_dataset(Path(directory) / 'd.csv')
    spec = FeatureSpec('pooled', SENSORS, window_s)
    features = dataset_features(dataset, spec, dataset_rate_hz(dataset))
    features = features[:, [spec.names.index(name) for name in _COLUMNS]]
    full = np.flatnonzero(np.isfinite(features).all(axis=1))
    # Every stride-th window of each recording, counted from its first full one.
    sample = np.asarray(dataset.sample)[full] - spec.warmup_samples(dataset_rate_hz(dataset))
    taken = full[sample % stride == 0]
    return features[taken], state_values(dataset, 'd')[taken]


def gaussian_bayes(features, truth):
    """Return a function: features -> posterior-mean d (m) of per-value Gaussians."""
    labels = np.round(truth * 1e4).astype(int)
    model = QuadraticDiscriminantAnalysis(reg_param=0.01).fit(features, labels)
    levels = model.classes_ / 1e4
    return lambda x: model.predict_proba(x) @ levels


def main(argv=None):
    """Print R^2 of both models on every test dataset, per window length."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--train', required=True, help='dataset directory with d.csv')
    parser.add_argument('--test', nargs='+', required=True, help='dataset directories')
    parser.add_argument('--window-s', type=float, nargs='+', default=[3.0, 4.0],
                        help='window lengths, s (default 3 4)')
    parser.add_argument('--stride', type=int, default=5,
                        help='samples between the windows taken (default 5)')
    args = parser.parse_args(argv)
    print('| window | model | ' + ' | '.join(f'R^2 on {path}' for path in args.test) + ' |')
    print('|---|---|' + '---|' * len(args.test))
    for window_s in args.window_s:
        features, truth = window_features(args.train, window_s, args.stride)
        tests = [window_features(path, window_s, 1) for path in args.test]
        trees = ExtraTreesRegressor(200, min_samples_leaf=20, max_features=1.0, n_jobs=2,
                                    random_state=0).fit(features, truth)
        models = {'extra trees': trees.predict, 'Gaussian Bayes': gaussian_bayes(features, truth)}
        for name, predict in models.items():
            scores = [r2_score(y, predict(x)) for x, y in tests]
            print(f'| {window_s:g} s | {name} | '
                  + ' | '.join(f'{value:.3f}' for value in scores) + ' |')


if __name__ == '__main__':
    main()
