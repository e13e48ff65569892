"""``lateral-line bench`` on a small bundle: the figures exist, agree and are sane."""

import json

from lateral_line_estimator.cli import main
from lateral_line_estimator.offline.estimator_bench import JSON_KEYS
import pytest


@pytest.fixture(scope='module')
def small_bundle(small_bundle):
    return small_bundle


def test_json_has_exactly_the_six_figures_and_the_evaluators_agree(small_bundle, capsys):
    assert main(['bench', '--models', str(small_bundle), '--updates', '20', '--json']) == 0
    captured = capsys.readouterr()
    figures = json.loads(captured.out)
    assert tuple(figures) == JSON_KEYS
    assert figures['max_abs_diff'] <= 1e-9
    assert figures['update_ms'] > 0 and figures['sklearn_update_ms'] > figures['update_ms']
    assert figures['speedup'] == pytest.approx(
        figures['sklearn_update_ms'] / figures['update_ms'])
    assert 0 < figures['load_s'] < 5 and 10 < figures['rss_mb'] < 2000
    assert 'sklearn_forest.to_sklearn()' in captured.err


def test_text_output_says_how_the_scikit_learn_forests_were_made(small_bundle, capsys):
    assert main(['bench', '--models', str(small_bundle), '--updates', '10']) == 0
    out = capsys.readouterr().out
    assert 'rebuilt exactly from the bundle arrays' in out and 'speedup' in out
    assert '2 states (f alpha)' in out


def test_aggregation_study_reports_every_variant(small_bundle, capsys):
    assert main(['bench', '--models', str(small_bundle), '--aggregation-study',
                 '--study-seconds', '4', '--json']) == 0
    rows = json.loads(capsys.readouterr().out)['aggregation_study']
    variants = {(row['aggregation'], row['samples']) for row in rows}
    assert ('none', 1) in variants and ('median', 25) in variants and ('mean', 100) in variants
    assert {row['state'] for row in rows} == {'f', 'alpha'}
    for row in rows:
        assert row['mae'] >= 0 and (row['delay_s'] is None or row['delay_s'] >= 0)


def test_a_missing_bundle_is_an_error(tmp_path, capsys):
    assert main(['bench', '--models', str(tmp_path / 'nothing')]) == 1
    assert 'manifest.json' in capsys.readouterr().err
