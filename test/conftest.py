"""
Test-wide settings and fixtures.

DDS discovery never leaves this host. Markers follow the folder a test lives in
(``nodes/``: ``ros``; ``system/``: ``system``; setup.cfg declares them), so
``pytest -m "not ros and not system"`` runs the ROS-free unit tests alone. The shared
bundles and bags are built once per session; ``support/`` holds the helpers.
"""

import os
from pathlib import Path

import pytest
from support.bag_data import build_bag_bundle, record_sweep_bag
from support.estimator_data import build_small_bundle

# Set before any test imports rclpy; .ci/run and tools/dev.sh set them too.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', '57')

#: Markers every test of a folder carries (folders under test/).
FOLDER_MARKERS = {'nodes': ('ros',), 'system': ('system',)}


def pytest_collection_modifyitems(config, items):
    """Mark each test by its folder (see :data:`FOLDER_MARKERS`)."""
    root = Path(__file__).parent
    for item in items:
        folder = Path(item.fspath).relative_to(root).parts[0]
        for marker in FOLDER_MARKERS.get(folder, ()):
            item.add_marker(marker)


@pytest.fixture(scope='session')
def small_bundle(tmp_path_factory):
    """Return the directory of the small f + alpha bundle (support.estimator_data)."""
    return build_small_bundle(tmp_path_factory.mktemp('small_bundle'))


@pytest.fixture(scope='session')
def bag_bundle(tmp_path_factory):
    """Return the directory of the small A + alpha bundle of the bag tests."""
    return build_bag_bundle(tmp_path_factory.mktemp('bag_bundle'))


@pytest.fixture(scope='session')
def sweep_bag(tmp_path_factory):
    """Return the short recorded yaw sweep bag (support.bag_data)."""
    return record_sweep_bag(tmp_path_factory.mktemp('bags') / 'sweep')


@pytest.fixture
def graph():
    """Yield a private ROS graph, closed after the test: ``support.ros_graph.RosGraph``."""
    # Imported here: only ROS tests use it, and the ROS-free runs need no rclpy.
    from support.ros_graph import RosGraph
    ros = RosGraph()
    yield ros
    ros.close()
