"""ament_pep257 docstring checks over the whole package."""

from ament_pep257.main import main
import pytest


@pytest.mark.linter
def test_pep257():
    assert main(argv=['.', 'test']) == 0, 'Found docstring style errors'
