"""
The study's sensor analysis (METHOD.md): sensitivity, rankings, M sweep, importance.

``lateral-line analyze`` runs it end to end; :func:`load_selection` hands the chosen
sensors of every state to training.
"""

from lateral_line_estimator.analysis.experiment import Experiment, experiments_from_dataset
from lateral_line_estimator.analysis.importance import oob_error_curve, oob_permutation_importance
from lateral_line_estimator.analysis.methods import BPNN_SETTINGS, make_model, METHODS
from lateral_line_estimator.analysis.report import (best_feature_sets, main_table, render_markdown,
                                                    write_report)
from lateral_line_estimator.analysis.runner import AnalysisResult, AnalysisSettings, run_analysis
from lateral_line_estimator.analysis.selection import (choose_m_r, load_selection, select_sensors,
                                                       SensorSelection)
from lateral_line_estimator.analysis.sensitivity import CRITERIA, rank_sensors, sensitivity
from lateral_line_estimator.analysis.sweep import SweepSettings
from lateral_line_estimator.analysis.validation import holdout_validation

__all__ = [
    'AnalysisResult', 'AnalysisSettings', 'best_feature_sets', 'BPNN_SETTINGS', 'choose_m_r',
    'CRITERIA',
    'Experiment', 'experiments_from_dataset', 'holdout_validation',
    'load_selection', 'main_table', 'make_model', 'METHODS', 'oob_error_curve',
    'oob_permutation_importance', 'rank_sensors', 'render_markdown', 'run_analysis',
    'select_sensors', 'SensorSelection', 'sensitivity', 'SweepSettings', 'write_report',
]
