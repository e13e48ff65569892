"""A bag with flipped bytes is one line of error, never a traceback (issue 19)."""

import shutil

from lateral_line_estimator import cli
from lateral_line_estimator.paths import default_models_dir
import pytest


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'clean'
    assert cli.main(['record', '--out', str(path), '--state', 'alpha=0.1',
                     '--duration', '8']) == 0
    return path


def corrupted(bag, tmp_path, start_fraction, count):
    """Return a copy of ``bag`` with ``count`` bytes flipped from a fraction of its file."""
    copy = tmp_path / 'corrupted'
    shutil.copytree(bag, copy)
    (mcap,) = copy.glob('*.mcap')
    data = bytearray(mcap.read_bytes())
    start = int(start_fraction * len(data)) if start_fraction >= 0 else len(data) - count
    for index in range(start, start + count):
        data[index] ^= 0x5A
    mcap.write_bytes(bytes(data))
    return copy


@pytest.mark.parametrize('start_fraction, count, pattern', [
    (0.17, 200, 'corrupted bag data after 0 messages: ZstdError'),   # inside a zstd chunk
    (-1, 100, 'not a readable rosbag2 bag'),                         # the summary and footer
])
def test_flipped_bytes_give_one_line_and_exit_code_1(bag, tmp_path, capsys, start_fraction,
                                                     count, pattern):
    path = corrupted(bag, tmp_path, start_fraction, count)
    capsys.readouterr()
    assert cli.main(['evaluate', '--models', str(default_models_dir()), '--bag', str(path)]) == 1
    error = capsys.readouterr().err
    assert error.count('\n') == 1 and pattern in error and str(path) in error
