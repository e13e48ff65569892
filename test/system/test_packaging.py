"""Build the package the way a robot does (colcon) and check what ``ros2 run`` relies on."""

import configparser
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGE = 'lateral_line_estimator'
NOT_SOURCE = ('.venv', '.git', 'build', 'install', 'log', '__pycache__', '*.egg-info',
              '.pytest_cache', '.hypothesis', 'out')


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    workspace = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(REPO, workspace / 'src' / PACKAGE, ignore=shutil.ignore_patterns(*NOT_SOURCE))
    env = dict(os.environ, COLCON_HOME=str(workspace / '.colcon'))
    result = subprocess.run(
        [sys.executable, '-m', 'colcon', 'build', '--base-paths', 'src',
         '--event-handlers', 'console_direct-'],
        cwd=workspace, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    return workspace / 'install'


def _ament_index_report(install):
    """Ask ament_index_python, in a fresh interpreter, where the package landed."""
    script = (
        'import json, ament_index_python as a\n'
        f'print(json.dumps({{"packages": sorted(a.get_packages_with_prefixes()),'
        f' "prefix": a.get_package_prefix("{PACKAGE}"),'
        f' "share": a.get_package_share_directory("{PACKAGE}")}}))\n')
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install / PACKAGE))
    output = subprocess.run([sys.executable, '-c', script], env=env, check=True,
                            capture_output=True, text=True).stdout
    return json.loads(output)


def _console_scripts():
    """Console scripts declared in setup.py, read from the source checkout's metadata."""
    output = subprocess.run([sys.executable, 'setup.py', '--quiet', 'egg_info', '--egg-base',
                             os.environ.get('TMPDIR', '/tmp')],
                            cwd=REPO, capture_output=True, text=True)
    assert output.returncode == 0, output.stderr
    entry_points = configparser.ConfigParser()
    entry_points.read(Path(os.environ.get('TMPDIR', '/tmp'), f'{PACKAGE}.egg-info',
                           'entry_points.txt'))
    return sorted(entry_points['console_scripts'])


def test_registered_in_ament_index(colcon_install):
    report = _ament_index_report(colcon_install)
    assert PACKAGE in report['packages']
    assert Path(report['prefix']) == colcon_install / PACKAGE


def test_every_executable_where_ros2_run_looks(colcon_install):
    lib = colcon_install / PACKAGE / 'lib' / PACKAGE
    scripts = _console_scripts()
    assert 'lateral-line' in scripts
    for name in scripts:
        assert (lib / name).is_file(), f'{name} missing from {lib}'
        assert os.access(lib / name, os.X_OK), f'{name} is not executable'


def test_share_directory_holds_data_files(colcon_install):
    share = Path(_ament_index_report(colcon_install)['share'])
    assert (share / 'package.xml').is_file()
    for folder in ('launch', 'config', 'models', 'bags'):
        tracked = sorted(p.relative_to(REPO) for p in (REPO / folder).rglob('*')
                         if p.is_file() and '__pycache__' not in p.parts)
        assert tracked, f'{folder}/ has no files to install'
        for relative in tracked:
            assert (share / relative).is_file(), f'{relative} not installed under {share}'


def test_the_offline_tools_run_from_the_install_as_ros2_run_starts_them(colcon_install):
    """README: after colcon build, ``ros2 run lateral_line_estimator lateral-line ...``."""
    prefix = colcon_install / PACKAGE
    site = next(prefix.glob('lib/python3*/site-packages'))
    # What sourcing install/setup.bash puts in front of the interpreter's own path.
    env = dict(os.environ, PYTHONPATH=str(site), AMENT_PREFIX_PATH=str(prefix))
    result = subprocess.run([str(prefix / 'lib' / PACKAGE / 'lateral-line'), '--help'],
                            env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    for subcommand in ('simulate', 'train', 'evaluate', 'record', 'bench'):
        assert subcommand in result.stdout
