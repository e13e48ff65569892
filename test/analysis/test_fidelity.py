"""The fidelity check: C1/C2 of a dataset against the flume study's measured table."""

import json
import math

from lateral_line_estimator.analysis.fidelity import (compare_experiment, dataset_sensitivity,
                                                      fidelity, GOALS, load_study,
                                                      spearman_rho, summarise)
from lateral_line_estimator.cli import main
from lateral_line_estimator.layout import SENSORS, STATES
import numpy as np
import pytest


@pytest.fixture(scope='module')
def small_study(tmp_path_factory):
    """Two simulated study experiments, one short recording per grid value."""
    directory = tmp_path_factory.mktemp('fidelity_data')
    for name in ('d', 'gamma'):
        assert main(['simulate', '--experiment', name, '--out', str(directory), '--seed', '3',
                     '--recordings', '1', '--samples', '50', '--lead-in-s', '1',
                     '--warmup-s', '3']) == 0
    return directory


def test_shipped_study_table_is_complete_and_cited():
    study = load_study()
    assert 'measurements' in study['source']
    for criterion in ('C1', 'C2'):
        assert sorted(study[criterion]) == sorted(STATES)
        for values in study[criterion].values():
            assert values.shape == (len(SENSORS),) and np.all(values > 0)
    assert study['C2']['d'][0] == pytest.approx(11.3143)  # P0, SENSORS order
    assert study['C2']['alpha'][SENSORS.index('PR1')] == pytest.approx(4.1315)


def test_identical_tables_agree_perfectly():
    study = load_study()
    entry = compare_experiment(study['C1']['d'], study['C2']['d'],
                               study['C1']['d'], study['C2']['d'])
    assert entry['rho'] == pytest.approx(1.0)
    assert entry['median_ratio'] == pytest.approx(1.0)
    assert entry['p0_range_pa']['data'] == pytest.approx(11.3143 / 0.3165)
    summary = summarise({'d': entry})
    assert summary['met'] == {'mean_rho': True, 'min_rho': True, 'median_ratio': True,
                              'p0_c2': True}


def test_ratio_and_rank_correlation_of_known_tables():
    study_c2 = np.arange(1.0, 10.0)
    study_c1 = np.full(9, 0.2)
    half = compare_experiment(study_c1, study_c2 / 2, study_c1, study_c2)
    assert list(half['ratio'].values()) == pytest.approx([0.5] * 9)
    assert half['rho'] == pytest.approx(1.0)
    reversed_entry = compare_experiment(study_c1, study_c2[::-1], study_c1, study_c2)
    assert reversed_entry['rho'] == pytest.approx(-1.0)
    summary = summarise({'a': half, 'b': reversed_entry})
    assert summary['mean_rho'] == pytest.approx(0.0)
    assert summary['min_rho'] == pytest.approx(-1.0)
    assert summary['p0_c2_ratio'] == {'a': pytest.approx(0.5), 'b': pytest.approx(9.0)}
    assert summary['met']['p0_c2'] is False
    assert summary['met']['median_ratio'] is (1 / GOALS['median_ratio_factor']
                                              <= summary['median_ratio']
                                              <= GOALS['median_ratio_factor'])
    assert math.isnan(spearman_rho(np.ones(9), study_c2))


def test_dataset_sensitivity_reads_the_files_present(small_study):
    table, missing = dataset_sensitivity(small_study)
    assert sorted(table['C2']) == ['d', 'gamma']
    assert missing == [name for name in STATES if name not in ('d', 'gamma')]
    assert np.all(table['C2']['d'] > 0) and np.all(table['C1']['d'] <= 1.0)
    report = fidelity(small_study)
    assert set(report['experiments']) == {'d', 'gamma'}
    assert -1.0 <= report['summary']['mean_rho'] <= 1.0


def test_an_experiment_off_the_study_grid_counts_for_rho_only(small_study, tmp_path, capsys):
    """C2 is the mean step between neighbouring values: another grid, another size."""
    off_grid = tmp_path / 'off_grid'
    off_grid.mkdir()
    lines = (small_study / 'd.csv').read_text().splitlines()
    kept_values = sorted({float(line.split(',')[1]) for line in lines[1:]})[::2]
    (off_grid / 'd.csv').write_text('\n'.join(
        [lines[0]] + [line for line in lines[1:] if float(line.split(',')[1]) in kept_values])
        + '\n')
    (off_grid / 'gamma.csv').write_text((small_study / 'gamma.csv').read_text())
    report = fidelity(off_grid)
    assert report['experiments']['d']['on_study_grid'] is False
    assert report['experiments']['d']['levels'] == pytest.approx(kept_values)
    assert report['experiments']['gamma']['on_study_grid'] is True
    summary = report['summary']
    assert summary['off_grid'] == ['d'] and set(summary['p0_c2_ratio']) == {'gamma'}
    assert summary['median_ratio'] == pytest.approx(
        np.median(list(report['experiments']['gamma']['ratio'].values())))
    assert summary['mean_rho'] == pytest.approx(np.mean(
        [report['experiments'][name]['rho'] for name in ('d', 'gamma')]))
    assert main(['fidelity', '--data', str(off_grid)]) == 0
    assert "d: 4 values, not the study's grid of 7 (-45 to 45 mm)" in capsys.readouterr().out


def test_cli_json_figures_and_empty_directory(small_study, tmp_path, capsys):
    out = tmp_path / 'report'
    assert main(['fidelity', '--data', str(small_study), '--json', '--out', str(out)]) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert set(report) == {'data', 'study_source', 'experiments', 'missing', 'summary'}
    assert set(report['summary']) >= {'mean_rho', 'min_rho', 'median_ratio', 'met', 'off_grid'}
    assert set(report['experiments']['d']) >= {'rho', 'ratio', 'median_ratio', 'p0_c2_pa',
                                               'p0_range_pa', 'levels', 'on_study_grid'}
    assert report['summary']['off_grid'] == []  # simulated on the study's grids
    assert 'skipped' in captured.err and 'alpha' in captured.err
    assert json.loads((out / 'fidelity.json').read_text()) == report
    assert (out / 'fidelity_d.png').stat().st_size > 1000
    assert (out / 'fidelity_gamma.png').is_file()

    assert main(['fidelity', '--data', str(small_study)]) == 0
    assert 'mean rho' in capsys.readouterr().out

    empty = tmp_path / 'empty'
    empty.mkdir()
    assert main(['fidelity', '--data', str(empty)]) == 1
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and 'no study experiment file' in error[0]
