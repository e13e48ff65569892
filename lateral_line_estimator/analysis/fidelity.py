"""
How closely a dataset's sensor sensitivities match the flume study's measurements.

The study measured C1 and C2 (METHOD.md, ``analysis.sensitivity``) per sensor and
experiment; ``study_sensitivity.json`` beside this module holds them. This module
computes the same criteria from a directory of study CSVs (``<state>.csv``, as
``lateral-line simulate --experiment all`` writes them or as converted from one's own
flume recordings) and compares, per experiment:

- ``rho``: Spearman rank correlation of C2 over the nine sensors (do the sensors rank
  the same?), dimensionless, -1..1;
- ``ratio``: C2 of the dataset over C2 measured, per sensor (is the size right?);
- P0's C2 (Pa) and its range of means C2/C1 (Pa), dataset against measured.

The summary gives the mean and minimum rho over the experiments, the median ratio
over every (sensor, experiment) pair and whether each goal of :data:`GOALS` is met.
C2 is the mean change between neighbouring values of the experiment, so its size
depends on the values swept: the size goals (ratio, P0's C2) count only the experiments
whose values are the study's grid (``layout.STATE_SPECS``), and the others are listed
as ``off_grid``; rho, a comparison of ranks, counts every experiment.
No ROS here: the functions take arrays, dicts and paths.
"""

from importlib import resources
import json
import math
from pathlib import Path

from lateral_line_estimator.analysis.sensitivity import sensitivity
from lateral_line_estimator.layout import SENSORS, STATE_SPECS, STATES
from lateral_line_estimator.offline.datasets import read_dataset
import numpy as np
from scipy.stats import spearmanr

#: The study's measured table, shipped with the package.
STUDY_FILE = 'study_sensitivity.json'

#: Fidelity goals: mean and minimum Spearman rho of C2 over the experiments, the
#: largest factor (either direction) the median magnitude ratio and P0's C2 may be off.
GOALS = {'mean_rho': 0.8, 'min_rho': 0.6, 'median_ratio_factor': 1.5, 'p0_c2_factor': 1.5}

NOSE = SENSORS[0]


def load_study(path=None):
    """
    Return the measured table ``{'C1': {exp: (9,) array}, 'C2': {exp: (9,) array Pa}}``.

    ``path`` defaults to the copy shipped in the package; sensors are put in
    ``layout.SENSORS`` order (the file names its own order).
    """
    if path is None:
        text = resources.files('lateral_line_estimator.analysis').joinpath(
            STUDY_FILE).read_text(encoding='utf-8')
    else:
        text = Path(path).read_text(encoding='utf-8')
    data = json.loads(text)
    order = [data['sensors'].index(name) for name in SENSORS]
    return {'C1': {exp: np.asarray(values, dtype=float)[order]
                   for exp, values in data['C1'].items()},
            'C2': {exp: np.asarray(values, dtype=float)[order]
                   for exp, values in data['C2_pa'].items()},
            'source': data.get('source', '')}


def dataset_sensitivity(directory, experiments=STATES):
    """
    Return ``(table, missing)`` of the study CSVs in ``directory``.

    ``table`` is ``{'C1': {exp: (9,)}, 'C2': {exp: (9,) Pa}, 'levels': {exp: (p,)}}``
    for every experiment of ``experiments`` whose ``<exp>.csv`` exists (``levels`` the
    distinct values swept, SI, ascending); ``missing`` lists the others.
    """
    directory = Path(directory)
    table = {'C1': {}, 'C2': {}, 'levels': {}}
    missing = []
    for name in experiments:
        path = directory / f'{name}.csv'
        if not path.is_file():
            missing.append(name)
            continue
        dataset = read_dataset(path)
        result = sensitivity(dataset.hpv, dataset.values)
        table['levels'][name] = np.unique(dataset.values)
        for criterion in ('C1', 'C2'):
            table[criterion][name] = np.array([result[criterion][s] for s in SENSORS])
    return table, missing


def spearman_rho(first, second):
    """Return the Spearman rank correlation of two (9,) arrays (nan if one is constant)."""
    first, second = np.asarray(first, dtype=float), np.asarray(second, dtype=float)
    if np.ptp(first) == 0 or np.ptp(second) == 0:
        return math.nan
    return float(spearmanr(first, second).statistic)


def _range_pa(c1, c2):
    """Return the range of means C2/C1 (Pa), 0 where C1 is 0 (means that do not move)."""
    return float(c2 / c1) if c1 > 0 else 0.0


def compare_experiment(c1, c2, study_c1, study_c2):
    """
    Compare one experiment's criteria, each (9,) in ``layout.SENSORS`` order.

    Returns a dict: ``rho`` (Spearman of C2), ``ratio`` {sensor: C2 / measured C2},
    ``median_ratio``, ``p0_c2_pa`` and ``p0_range_pa`` each as {'data', 'study'} in Pa,
    and ``c2_pa`` {'data', 'study'} {sensor: Pa}.
    """
    c1, c2 = np.asarray(c1, dtype=float), np.asarray(c2, dtype=float)
    study_c1, study_c2 = np.asarray(study_c1, dtype=float), np.asarray(study_c2, dtype=float)
    ratio = c2 / study_c2
    return {
        'rho': spearman_rho(c2, study_c2),
        'ratio': dict(zip(SENSORS, ratio.tolist())),
        'median_ratio': float(np.median(ratio)),
        'p0_c2_pa': {'data': float(c2[0]), 'study': float(study_c2[0])},
        'p0_range_pa': {'data': _range_pa(c1[0], c2[0]),
                        'study': _range_pa(study_c1[0], study_c2[0])},
        'c2_pa': {'data': dict(zip(SENSORS, c2.tolist())),
                  'study': dict(zip(SENSORS, study_c2.tolist()))},
        'c1': {'data': dict(zip(SENSORS, c1.tolist())),
               'study': dict(zip(SENSORS, study_c1.tolist()))},
    }


def on_study_grid(name, levels):
    """Return True when ``levels`` (SI, ascending) are experiment ``name``'s study grid."""
    grid = np.asarray(STATE_SPECS[name].grid, dtype=float)
    return bool(len(levels) == len(grid)
                and np.allclose(levels, grid, rtol=0, atol=1e-6 * np.ptp(grid)))


def _within(value, factor):
    return bool(np.isfinite(value) and value > 0 and 1.0 / factor <= value <= factor)


def summarise(experiments, goals=GOALS):
    """
    Return the summary of per-experiment comparisons (``compare_experiment`` results).

    Mean and minimum rho over the experiments; the median C2 ratio over every
    (sensor, experiment) pair and P0's C2 ratio per experiment, both over the
    experiments on the study's grid (an entry's ``on_study_grid``, True when absent);
    ``off_grid`` the others; and per goal whether it is met.
    """
    rhos = np.array([entry['rho'] for entry in experiments.values()])
    sized = {name: entry for name, entry in experiments.items()
             if entry.get('on_study_grid', True)}
    ratios = np.array([value for entry in sized.values() for value in entry['ratio'].values()])
    p0 = {name: entry['p0_c2_pa']['data'] / entry['p0_c2_pa']['study']
          for name, entry in sized.items()}
    mean_rho = float(np.nanmean(rhos)) if len(rhos) else math.nan
    min_rho = float(np.nanmin(rhos)) if len(rhos) else math.nan
    median_ratio = float(np.median(ratios)) if len(ratios) else math.nan
    return {
        'experiments': list(experiments),
        'off_grid': [name for name in experiments if name not in sized],
        'mean_rho': mean_rho,
        'min_rho': min_rho,
        'median_ratio': median_ratio,
        'p0_c2_ratio': p0,
        'goals': goals,
        'met': {
            'mean_rho': bool(mean_rho >= goals['mean_rho']),
            'min_rho': bool(min_rho >= goals['min_rho']),
            'median_ratio': _within(median_ratio, goals['median_ratio_factor']),
            'p0_c2': bool(p0) and all(_within(value, goals['p0_c2_factor'])
                                      for value in p0.values()),
        },
    }


def fidelity(directory, study=None):
    """
    Return the full comparison of the study CSVs in ``directory`` with the measurements.

    ``study`` is a :func:`load_study` table (default: the shipped one). The result holds
    ``experiments`` {name: compare_experiment result}, ``missing`` (experiments with no
    file) and ``summary``. Raises ``ValueError`` when the directory holds none of them.
    """
    study = load_study() if study is None else study
    table, missing = dataset_sensitivity(directory)
    if not table['C2']:
        raise ValueError(f'{directory}: no study experiment file ({", ".join(STATES)} .csv)')
    experiments = {}
    for name, levels in table['levels'].items():
        entry = compare_experiment(table['C1'][name], table['C2'][name], study['C1'][name],
                                   study['C2'][name])
        entry['levels'] = levels.tolist()
        entry['on_study_grid'] = on_study_grid(name, levels)
        experiments[name] = entry
    return {'data': str(directory), 'study_source': study.get('source', ''),
            'experiments': experiments, 'missing': missing,
            'summary': summarise(experiments)}


def format_table(report):
    """Return the comparison as a plain-text table (one line per experiment, then goals)."""
    lines = [f'{"exp":<6} {"rho":>6} {"P0 C2":>7} {"study":>7} {"P0 rng":>7} {"study":>7} '
             f'{"median":>7}  flanks C2 (data / study, Pa)']
    for name, entry in report['experiments'].items():
        flanks = np.array(list(entry['c2_pa']['data'].values())[1:])
        study = np.array(list(entry['c2_pa']['study'].values())[1:])
        lines.append(
            f'{name:<6} {entry["rho"]:6.2f} {entry["p0_c2_pa"]["data"]:7.2f} '
            f'{entry["p0_c2_pa"]["study"]:7.2f} {entry["p0_range_pa"]["data"]:7.1f} '
            f'{entry["p0_range_pa"]["study"]:7.1f} {entry["median_ratio"]:7.2f}  '
            f'{flanks.min():.2f}-{flanks.max():.2f} / {study.min():.2f}-{study.max():.2f}')
    summary = report['summary']
    goals, met = summary['goals'], summary['met']
    lines += [
        f'mean rho {summary["mean_rho"]:.2f} (goal >= {goals["mean_rho"]}: '
        f'{"met" if met["mean_rho"] else "not met"}), '
        f'min rho {summary["min_rho"]:.2f} (goal >= {goals["min_rho"]}: '
        f'{"met" if met["min_rho"] else "not met"})',
        f'median C2 ratio data/study {summary["median_ratio"]:.2f} (goal within '
        f'{goals["median_ratio_factor"]}x: {"met" if met["median_ratio"] else "not met"}); '
        f'P0 C2 within {goals["p0_c2_factor"]}x in every experiment: '
        f'{"met" if met["p0_c2"] else "not met"}']
    for name in summary['off_grid']:
        spec, levels = STATE_SPECS[name], report['experiments'][name]['levels']
        lines.append(
            f"{name}: {len(levels)} values, not the study's grid of {len(spec.grid)} "
            f'({spec.to_report(spec.grid[0]):g} to {spec.to_report(spec.grid[-1]):g} '
            f'{spec.report_unit}): its C2 is the mean change between neighbouring values, '
            'so the size goals leave it out; its rho still counts')
    if report['missing']:
        lines.append(f'skipped (no file): {", ".join(report["missing"])}')
    return '\n'.join(lines)
