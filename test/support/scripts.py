"""The repository's scripts (tools/, benchmarks/) imported as modules, for their tests."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def load_script(relative_path):
    """Return the module of the script at ``relative_path`` from the repository root."""
    path = ROOT / relative_path
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
