"""The whole analysis on small synthetic dataset files: numbers, keys, report files."""

import json

from lateral_line_estimator.analysis import (AnalysisSettings, best_feature_sets,
                                             experiments_from_dataset, load_selection,
                                             run_analysis, SweepSettings, write_report)
from lateral_line_estimator.layout import SENSORS, STATE_SPECS, STATES
from lateral_line_estimator.offline.datasets import read_dataset, write_metadata
import numpy as np
import pytest
from support.synthetic_study import write_synthetic_joint, write_synthetic_study


SMALL = AnalysisSettings(sweep=SweepSettings(n_trees=8, methods=('RF', 'REG')), final_trees=16)


@pytest.fixture(scope='module')
def analysed(tmp_path_factory):
    directory = tmp_path_factory.mktemp('data')
    experiments = experiments_from_dataset(read_dataset(write_synthetic_study(directory, 'd')),
                                           'd.csv')
    result = run_analysis(experiments, SMALL, n_jobs=1, progress=False)
    return result, experiments


def test_sensitivity_ranking_and_selection_find_the_carrying_sensors(analysed):
    result, _ = analysed
    entry = result.summary['experiments']['d']
    assert entry['rankings']['C2'][:2] == ['P0', 'PL1']
    assert entry['sensitivity']['C2']['P0'] == pytest.approx(20.0 / 6, rel=0.1)
    selection = entry['feature_sets']['sample']['selection']
    assert selection['sensors'][0] == 'P0' and selection['m_r'] == len(selection['sensors'])
    assert selection['grouped_cv']['r2'] > 0.9
    assert entry['feature_sets']['sample']['importance']['order'][0] == 'P0'


def test_sweep_holds_every_method_criterion_and_m(analysed):
    result, _ = analysed
    sweep = result.summary['experiments']['d']['feature_sets']['sample']['sweep']
    assert set(sweep) == {'RF', 'REG'}
    for by_criterion in sweep.values():
        assert set(by_criterion) == {'C1', 'C2'}
        for criterion, by_m in by_criterion.items():
            assert sorted(by_m, key=int) == [str(m) for m in range(1, 10)]
            assert sorted(by_m['9']['sensors']) == sorted(SENSORS)
            for entry in by_m.values():
                assert {'r2', 'mae', 'n'} <= set(entry['in_sample']) & set(entry['grouped_cv'])
    # M = 9 is one fit, shared by both rankings.
    assert sweep['RF']['C1']['9']['grouped_cv'] == sweep['RF']['C2']['9']['grouped_cv']
    assert sweep['REG']['C2']['1']['f_pvalue'] < 1e-6  # P0 alone explains d
    # A forest scored on its own samples looks better than on held-out recordings.
    assert sweep['RF']['C2']['2']['in_sample']['r2'] > sweep['RF']['C2']['2']['grouped_cv']['r2']


def test_validation_and_oob_curve(analysed):
    result, experiments = analysed
    by_set = result.summary['experiments']['d']['feature_sets']['sample']
    validation = by_set['validation']
    assert validation['n'] + validation['n_train'] == experiments[0].n_samples
    assert [v for v, _ in validation['mae_per_value']] == pytest.approx(STATE_SPECS['d'].grid)
    assert by_set['oob_curve']['n_trees'][-1] == 16 and 8 in by_set['oob_curve']['n_trees']
    prediction = result.predictions['d', 'sample']
    assert prediction['grouped_cv'].shape == prediction['truth'].shape


def test_report_files_and_load_selection(analysed, tmp_path):
    result, _ = analysed
    written = write_report(result, tmp_path, {'data': {'dir': 'synthetic', 'simulated': True}})
    assert {path.name for path in written} >= {'analysis.json', 'report.md',
                                               'sweep_d_sample.png', 'estimated_d_sample.png',
                                               'importance_d_sample.png', 'oob_d_sample.png'}
    for path in written:
        if path.suffix == '.png':
            assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    data = json.loads((tmp_path / 'analysis.json').read_text())
    assert data['format'] == 'lateral_line_estimator.analysis' and data['format_version'] == 1
    report = (tmp_path / 'report.md').read_text()
    assert '| sensor | C1 (1) | C2 (Pa) |' in report and 'SIMULATED' in report
    assert '| d | mm | ' in report and '80/20' in report and 'Goal grouped-CV R^2' in report
    selection = load_selection(tmp_path / 'analysis.json')
    chosen = data['experiments']['d']['feature_sets']['sample']['selection']
    assert selection['d'].sensors == tuple(chosen['sensors'])


def test_a_dataset_without_pretreatment_json_is_refused(tmp_path):
    write_synthetic_study(tmp_path, 'f')
    (tmp_path / 'pretreatment.json').unlink()
    with pytest.raises(ValueError, match='pretreatment.json'):
        experiments_from_dataset(read_dataset(tmp_path / 'f.csv'))


def test_joint_protocol_gives_one_experiment_per_state(tmp_path):
    experiments = experiments_from_dataset(read_dataset(write_synthetic_joint(tmp_path)))
    assert [e.name for e in experiments] == [f'joint:{state}' for state in STATES]
    amplitude = experiments[STATES.index('A')]
    folds = amplitude.folds(5)
    for group in np.unique(amplitude.groups):  # a recording never straddles folds
        assert len(np.unique(folds[amplitude.groups == group])) == 1
    settings = AnalysisSettings(sweep=SweepSettings(n_trees=4, methods=('RF',)),
                                final_trees=6)
    result = run_analysis([amplitude], settings, progress=False)
    entry = result.summary['experiments']['joint:A']
    assert entry['protocol'] == 'joint' and entry['rankings']['C2'][0] == 'P0'
    assert set(entry['values']) <= set(STATE_SPECS['A'].grid)


def test_study_folds_hold_out_one_recording_of_every_value(analysed):
    _, experiments = analysed
    experiment = experiments[0]
    folds = experiment.folds(5)
    for fold in range(5):
        held = folds == fold
        assert set(np.unique(experiment.levels[held])) == set(STATE_SPECS['d'].grid)
        assert len(np.unique(experiment.groups[held])) == len(STATE_SPECS['d'].grid)


def test_feature_sets_are_analysed_side_by_side(tmp_path):
    write_synthetic_study(tmp_path, 'd', samples=20)
    # At 5 Hz the default 2 s window spans 10 samples: 9 warm-up rows per recording.
    write_metadata(tmp_path, {'rate_hz': 5.0,
                              'smoothing': {'sigma_s': 0.04, 'width_sigmas': 3.0}})
    experiments = experiments_from_dataset(read_dataset(tmp_path / 'd.csv'))
    settings = AnalysisSettings(sweep=SweepSettings(n_trees=4, methods=('RF',)),
                                final_trees=6, feature_sets=('sample', 'window'))
    result = run_analysis(experiments, settings, progress=False)
    by_set = result.summary['experiments']['d']['feature_sets']
    recordings = 5 * len(STATE_SPECS['d'].grid)
    assert by_set['sample']['selection']['grouped_cv']['n'] == recordings * 20
    assert by_set['window']['selection']['grouped_cv']['n'] == recordings * (20 - 9)
    assert by_set['window']['importance']['order'][0] == 'P0_mean'
    assert len(by_set['window']['importance']['features']) > len(SENSORS)
    written = {path.name for path in write_report(result, tmp_path / 'report', {})}
    assert {'sweep_d_sample.png', 'sweep_d_window.png'} <= written
    report = (tmp_path / 'report' / 'report.md').read_text()
    assert '## Feature sets side by side' in report
    best = max(('sample', 'window'),
               key=lambda name: by_set[name]['selection']['grouped_cv']['r2'])
    assert best_feature_sets(result.summary) == {'d': best}
