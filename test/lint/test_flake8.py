"""ament_flake8 over the whole package, as ROS packages run it."""

from pathlib import Path
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.linter
def test_flake8():
    # In a process of its own: flake8 forks workers, and a fork of a test process whose
    # DDS threads run (after the node tests) can crash or hang.
    result = subprocess.run([sys.executable, '-c', 'import sys\n'
                             'from ament_flake8.main import main\n'
                             'sys.exit(main(argv=[]))'],
                            cwd=REPO, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f'code style errors / warnings:\n{result.stdout}'
