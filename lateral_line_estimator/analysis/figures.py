"""
PNG figures of an analysis, axes labelled with units.

Figures are matplotlib ``Figure`` objects written by the Agg renderer, never pyplot:
no global figure state and no display needed. Values are drawn in report units (deg,
mm, Hz: ``StateSpec.report_scale``); squared errors in report units squared.
"""

from lateral_line_estimator.analysis.sensitivity import CRITERIA
from matplotlib.figure import Figure
import numpy as np

_LINESTYLES = {'C1': '--', 'C2': '-'}
_SCATTER_POINTS = 3000


def figure_stem(experiment, feature_set):
    """Return the file-name stem of one experiment's figures (no ':' in file names)."""
    return f'{experiment.replace(":", "-")}_{feature_set}'


def _label(entry):
    """Return e.g. 'relative yaw alpha (deg)' for an experiment entry of analysis.json."""
    return f'{entry["description"]} {entry["state"]} ({entry["report_unit"]})'


def sweep_figure(entry, feature_set, path):
    """Plot R^2 and MAE against M per method and criterion, grouped CV and in-sample."""
    sweep = entry['feature_sets'][feature_set]['sweep']
    scale = entry['report_scale']
    figure = Figure(figsize=(11, 8))
    axes = figure.subplots(2, 2, sharex=True)
    for column, scoring in enumerate(('grouped_cv', 'in_sample')):
        for method_index, (method, by_criterion) in enumerate(sweep.items()):
            for criterion in CRITERIA:
                by_m = by_criterion[criterion]
                ms = sorted(int(m) for m in by_m)
                style = {'color': f'C{method_index}', 'linestyle': _LINESTYLES[criterion],
                         'marker': 'o', 'markersize': 3, 'label': f'{method} {criterion}'}
                axes[0, column].plot(ms, [by_m[str(m)][scoring]['r2'] for m in ms], **style)
                axes[1, column].plot(ms, [by_m[str(m)][scoring]['mae'] * scale for m in ms],
                                     **style)
        title = 'grouped CV by recording' if scoring == 'grouped_cv' else 'in-sample (study)'
        axes[0, column].set_title(f'{entry["state"]}: {title}')
        axes[0, column].set_ylabel('R^2 (1)')
        axes[1, column].set_ylabel(f'MAE ({entry["report_unit"]})')
        axes[1, column].set_xlabel('number of sensors M (1)')
    axes[0, 0].legend(fontsize='small', ncol=2)
    _save(figure, path)


def estimated_figure(entry, prediction, path, seed=0):
    """Plot estimated against actual state (RF at M_r), grouped CV and in-sample."""
    scale = entry['report_scale']
    truth = prediction['truth'] * scale
    levels = prediction['levels'] * scale
    rng = np.random.default_rng(seed)
    shown = rng.choice(len(truth), min(len(truth), _SCATTER_POINTS), replace=False)
    figure = Figure(figsize=(11, 5))
    axes = figure.subplots(1, 2, sharex=True, sharey=True)
    span = [min(levels.min(), truth.min()), max(levels.max(), truth.max())]
    for axis, scoring in zip(axes, ('grouped_cv', 'in_sample')):
        estimate = prediction[scoring] * scale
        axis.plot(truth[shown], estimate[shown], '.', alpha=0.2, markersize=3,
                  label='samples')
        values = np.unique(levels)
        means = [estimate[levels == value].mean() for value in values]
        spreads = [estimate[levels == value].std() for value in values]
        axis.errorbar(values, means, yerr=spreads, fmt='o', color='C3', capsize=3,
                      label='mean +- std per true value')
        axis.plot(span, span, 'k--', linewidth=1, label='ideal')
        title = 'grouped CV by recording' if scoring == 'grouped_cv' else 'in-sample (study)'
        axis.set_title(f'{entry["state"]}: {title}')
        axis.set_xlabel(f'actual {_label(entry)}')
        axis.set_ylabel(f'estimated {_label(entry)}')
        axis.legend(fontsize='small')
    _save(figure, path)


def importance_figure(entry, feature_set, path):
    """Plot the per-tree OOB permutation importance I_k of every feature as bars."""
    importance = entry['feature_sets'][feature_set]['importance']
    figure = Figure(figsize=(8, 4.5))
    axis = figure.subplots()
    axis.bar(importance['features'], importance['importance'], color='C0')
    axis.set_xlabel('sensor feature')
    axis.set_ylabel('importance I_k = mean dMSE / std dMSE (1)')
    axis.set_title(f'{entry["state"]}: OOB permutation importance, '
                   f'{importance["n_trees"]} trees')
    _save(figure, path)


def oob_figure(entry, feature_set, sweep_trees, path):
    """Plot the OOB mean squared error against the number of trees."""
    curve = entry['feature_sets'][feature_set]['oob_curve']
    scale = entry['report_scale']
    figure = Figure(figsize=(8, 4.5))
    axis = figure.subplots()
    axis.plot(curve['n_trees'], np.asarray(curve['mse']) * scale ** 2, color='C0')
    axis.axvline(sweep_trees, color='C3', linestyle=':', label=f'sweep: {sweep_trees} trees')
    axis.set_xlabel('number of trees (1)')
    axis.set_ylabel(f'OOB MSE ({entry["report_unit"]}^2)')
    axis.set_yscale('log')
    axis.set_title(f'{entry["state"]}: OOB error of the all-sensor forest')
    axis.legend()
    _save(figure, path)


def _save(figure, path):
    """Write ``figure`` as PNG."""
    figure.tight_layout()
    figure.savefig(path, dpi=100)
