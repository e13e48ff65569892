"""``lateral-line analyze`` end to end on small dataset files, through the real CLI."""

import json

from lateral_line_estimator.analysis import load_selection
from lateral_line_estimator.cli import main
from lateral_line_estimator.offline.datasets import write_metadata
import pytest
from support.synthetic_study import write_synthetic_study

FAST = ['--quick', '--methods', 'RF', 'REG', '--no-progress']


@pytest.fixture(scope='module')
def report(tmp_path_factory):
    data = tmp_path_factory.mktemp('data')
    for state in ('f', 'beta'):
        write_synthetic_study(data, state, samples=15)
    out = tmp_path_factory.mktemp('report')
    return data, out, main(['analyze', '--data', str(data), '--out', str(out), *FAST])


def test_analyze_writes_the_report_of_every_file_present(report, capsys):
    _, out, code = report
    assert code == 0
    data = json.loads((out / 'analysis.json').read_text())
    assert list(data['experiments']) == ['f', 'beta']  # layout.STATES order
    assert data['settings']['sweep']['n_trees'] == 10 and data['settings']['final_trees'] == 20
    assert data['data']['simulated'] is True and data['wall_time_s'] > 0
    assert data['cpu_time_s'] > 0 and 'CPU time' in (out / 'report.md').read_text()
    for name in ('f', 'beta'):
        for kind in ('sweep', 'estimated', 'importance', 'oob'):
            assert (out / f'{kind}_{name}_sample.png').stat().st_size > 1000
    assert set(load_selection(out / 'analysis.json')) == {'f', 'beta'}
    assert '## beta (`sample`)' in (out / 'report.md').read_text()


def test_experiments_option_selects_and_missing_files_fail(report, tmp_path, capsys):
    data, _, _ = report
    assert main(['analyze', '--data', str(data), '--out', str(tmp_path), '--experiments',
                 'beta', *FAST]) == 0
    assert 'beta: C' in capsys.readouterr().out
    assert list(json.loads((tmp_path / 'analysis.json').read_text())['experiments']) == ['beta']
    assert main(['analyze', '--data', str(data), '--out', str(tmp_path), '--experiments',
                 'alpha', *FAST]) == 1
    assert 'alpha.csv' in capsys.readouterr().err


def test_rf_is_required(report, tmp_path, capsys):
    data, _, _ = report
    assert main(['analyze', '--data', str(data), '--out', str(tmp_path), '--methods', 'REG',
                 '--quick', '--no-progress']) == 1
    assert 'must include RF' in capsys.readouterr().err


def test_features_all_analyses_every_feature_set():
    from lateral_line_estimator.cli import build_parser
    from lateral_line_estimator.commands.analyze import settings_from
    from lateral_line_estimator.estimation.features import FEATURE_SETS

    def feature_sets(*options):
        args = build_parser().parse_args(['analyze', '--data', 'd', '--out', 'o', *options])
        return settings_from(args).feature_sets

    assert feature_sets() == ('sample',)
    assert feature_sets('--features', 'all') == FEATURE_SETS
    assert feature_sets('--features', 'window', 'sample', 'window') == ('window', 'sample')


def test_feature_sets_without_sample_print_their_own_tables(tmp_path, capsys):
    data = tmp_path / 'data'
    data.mkdir()
    write_synthetic_study(data, 'f', samples=20)
    # At 5 Hz the default 2 s window spans 10 of the 20 samples.
    write_metadata(data, {'rate_hz': 5.0, 'smoothing': {'sigma_s': 0.04, 'width_sigmas': 3.0}})
    assert main(['analyze', '--data', str(data), '--out', str(tmp_path / 'out'),
                 '--features', 'pooled', 'window', *FAST]) == 0
    out = capsys.readouterr().out
    assert 'feature set pooled:' in out and 'feature set window:' in out
    assert out.count('f: C') == 2
    summary = json.loads((tmp_path / 'out' / 'analysis.json').read_text())
    assert list(summary['experiments']['f']['feature_sets']) == ['pooled', 'window']
