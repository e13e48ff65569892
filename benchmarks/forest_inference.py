"""
Forest inference per frame: scikit-learn ``predict`` against the packed evaluator.

Trains seven forests, one per state, on synthetic experiments the size of the study's
(grid values x 5 recordings x 250 samples of 9 sensors; 23,750 samples for alpha),
in two configurations: ``full`` (500 fully grown trees, the study's forest) and
``shipped`` (100 trees of at most 256 leaves, the size-limited kind a bundle ships).
For each it prints node counts, array sizes (raw and npz-compressed), load time from
npz, parity with scikit-learn, and the median time of a single-sample update, single
thread: scikit-learn per forest and for all seven, ``PackedForest.predict`` per
forest, and ``ForestSet.predict_one`` for the seven together.

Run from the repository root (a few minutes; ``--quick`` for a smoke run):

    .venv/bin/python benchmarks/forest_inference.py
"""

import argparse
import io
import statistics
import time

from lateral_line_estimator.estimation.forest import ForestSet, PackedForest
from lateral_line_estimator.layout import STATE_SPECS, STATES
from lateral_line_estimator.offline.sklearn_forest import pack_sklearn
import numpy as np
from sklearn.ensemble import RandomForestRegressor
from threadpoolctl import threadpool_limits

RECORDINGS = 5
SAMPLES_PER_RECORDING = 250
RATE_HZ = 50.0
WAKE_FREQUENCY_HZ = 0.8

CONFIGS = {
    'full': {'n_estimators': 500, 'max_leaf_nodes': None},
    'shipped': {'n_estimators': 100, 'max_leaf_nodes': 256},
}


def synthetic_experiment(state, noise_pa, rng):
    """
    Return (X (n, 9) HPVs in Pa, y (n,) state values in SI) for one state's experiment.

    Each sensor's mean HPV is a smooth function of the state; on top ride the wake's
    ripple (random phase per recording), a per-recording offset and white noise.
    """
    grid = np.asarray(STATE_SPECS[state].grid)
    recordings = len(grid) * RECORDINGS
    recording = np.repeat(np.arange(recordings), SAMPLES_PER_RECORDING)
    values = grid[recording // RECORDINGS]
    position = np.interp(values, (grid.min(), grid.max()), (-1.0, 1.0))
    time_s = np.tile(np.arange(SAMPLES_PER_RECORDING) / RATE_HZ, recordings)
    sensor = np.arange(9)
    phase = rng.uniform(0.0, 2.0 * np.pi, recordings)[recording]
    offset = rng.normal(0.0, 0.5, (recordings, 9))[recording]
    mean = (12.0 + sensor) * np.sin(position[:, None] * (1.0 + 0.3 * sensor) + 0.5 * sensor)
    ripple = 3.0 * np.sin(2.0 * np.pi * WAKE_FREQUENCY_HZ * time_s[:, None]
                          + phase[:, None] + 0.7 * sensor)
    noise = rng.normal(0.0, noise_pa, (len(values), 9))
    return mean + ripple + offset + noise, values


def median_seconds(call, calls):
    """Return the median wall time of ``call()`` over ``calls`` calls, after a warm-up."""
    call()
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def npz_bytes(forest):
    """Return the forest as a compressed npz, in memory."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **forest.to_arrays())
    return buffer.getvalue()


def load_npz(data):
    """Load a forest from npz bytes, without pickle."""
    with np.load(io.BytesIO(data), allow_pickle=False) as stored:
        return PackedForest.from_arrays(stored)


def run_config(name, params, args):
    """Train, measure and print one configuration."""
    rng = np.random.default_rng(args.seed)
    models, forests, samples = {}, {}, {}
    print(f'\n== {name}: {params["n_estimators"]} trees, max_leaf_nodes='
          f'{params["max_leaf_nodes"]}, noise {args.noise_pa} Pa')
    print(f'{"state":>6} {"samples":>8} {"nodes":>9} {"depth":>5} {"raw MB":>7} {"npz MB":>7} '
          f'{"load ms":>8} {"sklearn ms":>10} {"packed ms":>9} {"max |diff|":>10}')
    for state in STATES:
        X, y = synthetic_experiment(state, args.noise_pa, rng)
        model = RandomForestRegressor(
            n_estimators=params['n_estimators'], max_leaf_nodes=params['max_leaf_nodes'],
            max_features=3, bootstrap=True, random_state=args.seed, n_jobs=args.n_jobs)
        model.fit(X, y)
        model.set_params(n_jobs=None)  # prediction is timed single-threaded
        forest = pack_sklearn(model)
        data = npz_bytes(forest)
        load_s = median_seconds(lambda: load_npz(data), 5)
        probe = X[rng.choice(len(X), args.parity_samples, replace=False)]
        diff = np.max(np.abs(forest.predict(probe) - model.predict(probe)))
        sample = X[rng.integers(len(X))]
        sklearn_s = median_seconds(lambda: model.predict(sample[np.newaxis]), args.sklearn_calls)
        packed_s = median_seconds(lambda: forest.predict(sample), args.calls)
        print(f'{state:>6} {len(X):>8} {forest.n_nodes:>9} {forest.max_depth:>5} '
              f'{forest.nbytes / 1e6:>7.1f} {len(data) / 1e6:>7.1f} {load_s * 1e3:>8.1f} '
              f'{sklearn_s * 1e3:>10.2f} {packed_s * 1e3:>9.3f} {diff:>10.1e}')
        models[state], forests[state], samples[state] = model, forest, sample
    build_start = time.perf_counter()
    forest_set = ForestSet(forests)
    build_s = time.perf_counter() - build_start
    sklearn_all_s = median_seconds(
        lambda: [models[s].predict(samples[s][np.newaxis]) for s in STATES],
        max(3, args.sklearn_calls // len(STATES)))
    set_s = median_seconds(lambda: forest_set.predict_one(samples), args.calls)
    result = forest_set.predict_one(samples)
    worst = max(abs(result[s][0] - models[s].predict(samples[s][np.newaxis])[0])
                for s in STATES)
    nodes = sum(f.n_nodes for f in forests.values())
    raw_mb = sum(f.nbytes for f in forests.values()) / 1e6
    print(f'seven forests: {nodes} nodes, {raw_mb:.1f} MB packed; ForestSet built in '
          f'{build_s * 1e3:.0f} ms')
    print(f'  sklearn predict, 7 forests: {sklearn_all_s * 1e3:8.2f} ms per update')
    print(f'  ForestSet.predict_one     : {set_s * 1e3:8.3f} ms per update '
          f'({sklearn_all_s / set_s:.0f}x faster, max |diff| {worst:.1e})')
    print('  ablation, ForestSet.predict_one by settled-pair check interval (levels):')
    evaluator = forest_set._evaluator
    default = evaluator.check_every
    for every in (1, 2, 3, 4, 8, evaluator.depth + 1):
        evaluator.check_every = every
        label = 'never' if every > evaluator.depth else str(every)
        seconds = median_seconds(lambda: forest_set.predict_one(samples), args.calls)
        print(f'    {label:>5}: {seconds * 1e3:.3f} ms'
              + (' (default for this depth)' if every == default else ''))
    evaluator.check_every = default


def main(argv=None):
    """Run the benchmark; return the process exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--configs', default='shipped,full',
                        help='comma-separated configurations: ' + ', '.join(CONFIGS))
    parser.add_argument('--noise-pa', type=float, default=1.0,
                        help='white sensor noise in Pa (sets how big fully grown trees get)')
    parser.add_argument('--calls', type=int, default=300, help='timed calls, packed paths')
    parser.add_argument('--sklearn-calls', type=int, default=30, help='timed sklearn calls')
    parser.add_argument('--parity-samples', type=int, default=500)
    parser.add_argument('--n-jobs', type=int, default=2, help='training jobs (not timed)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--quick', action='store_true',
                        help='smoke run: 20 trees per forest, few timed calls')
    args = parser.parse_args(argv)
    if args.quick:
        for params in CONFIGS.values():
            params['n_estimators'] = 20
        args.calls, args.sklearn_calls = 20, 5
    print(f'numpy {np.__version__}; single-sample updates, medians, single thread')
    with threadpool_limits(1):
        for name in args.configs.split(','):
            run_config(name, CONFIGS[name], args)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
