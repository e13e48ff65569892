"""
Where the package's data live: the installed share directory, or the source tree.

``colcon build`` installs ``config/``, ``launch/``, ``models/`` and ``bags/`` under
``share/lateral_line_estimator`` and registers the package in the ament index; a pip
install into a virtual environment (``tools/dev.sh``) does neither, and the files are
read from the source tree. ROS-free: the ament index is read with
``ament_index_python`` when it is importable, which needs no running ROS.
"""

from pathlib import Path

PACKAGE = 'lateral_line_estimator'
#: The repository root of a source checkout (the parent of the package's folder).
SOURCE_ROOT = Path(__file__).resolve().parents[1]


def share_directory():
    """Return share/lateral_line_estimator when the package is indexed, else the source root."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE, print_warning=False))
    except (ImportError, LookupError, OSError):
        # No ament_index_python, the package not indexed (PackageNotFoundError is a
        # LookupError), or no AMENT_PREFIX_PATH at all (OSError): a source checkout.
        return SOURCE_ROOT


def share_path(relative):
    """Return ``relative`` (e.g. 'config/params.yaml') under :func:`share_directory`."""
    return share_directory() / relative


def default_models_dir():
    """Return the shipped model bundle: share/<package>/models, or the source tree's."""
    return share_path('models')


def default_params_file():
    """Return the nodes' default parameters, config/params.yaml (installed or source)."""
    return share_path('config/params.yaml')
