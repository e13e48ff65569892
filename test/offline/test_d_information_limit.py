"""tools/d_information_limit.py: the d ceiling study runs on simulated datasets and scores."""

from lateral_line_estimator.cli import main as cli_main
from support.scripts import load_script


def _tool():
    return load_script('tools/d_information_limit.py')


def _simulate(out, recordings, seed):
    assert cli_main(['simulate', '--experiment', 'd', '--out', str(out), '--recordings',
                     str(recordings), '--seed', str(seed), '--samples', '150']) == 0


def test_window_features_and_table(tmp_path, capsys):
    _simulate(tmp_path / 'train', 8, 11)
    _simulate(tmp_path / 'test', 2, 1)
    tool = _tool()
    features, truth = tool.window_features(tmp_path / 'test', 2.0, 1)
    # 7 values x 2 recordings, 51 full 100-sample windows in 150 samples each.
    assert features.shape == (7 * 2 * 51, 3) and truth.shape == (7 * 2 * 51,)
    # Stagnation (15.3 Pa) raised by the fin's mean jet: about 31 Pa over the d grid.
    assert 20 < features[:, 0].mean() < 45, 'nose mean: stagnation pressure plus the jet'
    assert (features[:, 1] > 1).all(), 'the nose oscillates at every d of the grid'
    # The front flanks share the nose's total head, so the flank mean can be above zero,
    # but it stays far below the nose's stagnation pressure.
    assert (features[:, 2] < features[:, 0] - 10).all(), 'the flanks read far below the nose'

    tool.main(['--train', str(tmp_path / 'train'), '--test', str(tmp_path / 'test'),
               '--window-s', '2'])
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith('| 2 s')]
    scores = {line.split('|')[2].strip(): float(line.split('|')[3]) for line in rows}
    assert set(scores) == {'extra trees', 'Gaussian Bayes'}
    # |d| from the nose's oscillation alone explains much of d; a broken feature or
    # model falls to R^2 <= 0.
    assert all(score > 0.4 for score in scores.values()), scores
