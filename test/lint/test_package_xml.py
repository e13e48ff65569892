"""package.xml declares every ROS package the code imports; LICENSE is the one it names."""

import ast
from pathlib import Path
import xml.etree.ElementTree as ElementTree

ROOT = Path(__file__).resolve().parents[2]
#: Top-level modules that come from ROS packages of the same name.
ROS_MODULE_SUFFIXES = ('_msgs', '_srvs', '_interfaces')
ROS_MODULES = ('rclpy', 'ament_index_python', 'launch', 'launch_ros')


def imported_ros_packages():
    """Return the ROS packages imported by the package and the launch file."""
    found = set()
    sources = [*(ROOT / 'lateral_line_estimator').rglob('*.py'),
               *(ROOT / 'launch').glob('*.py')]
    for path in sources:
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top in ROS_MODULES or top.endswith(ROS_MODULE_SUFFIXES):
                    found.add(top)
    return found


def test_every_imported_ros_package_is_an_exec_depend():
    manifest = ElementTree.parse(ROOT / 'package.xml').getroot()
    declared = {element.text for element in manifest.iter('exec_depend')}
    imported = imported_ros_packages()
    assert {'rclpy', 'rcl_interfaces', 'sensor_msgs'} <= imported
    assert imported <= declared, sorted(imported - declared)


def test_the_license_file_is_the_apache_license_package_xml_names():
    manifest = ElementTree.parse(ROOT / 'package.xml').getroot()
    assert manifest.find('license').text == 'Apache-2.0'
    text = (ROOT / 'LICENSE').read_text()
    assert 'Apache License' in text and 'Version 2.0, January 2004' in text
    assert 'END OF TERMS AND CONDITIONS' in text


#: The rosdep key of each Python distribution setup.py requires (None: no key needed).
ROSDEP_KEYS = {'setuptools': None, 'numpy': 'python3-numpy', 'scipy': 'python3-scipy',
               'scikit-learn': 'python3-sklearn', 'joblib': 'python3-joblib',
               'pyserial': 'python3-serial', 'rosbags': 'python3-rosbags-pip',
               'matplotlib': 'python3-matplotlib', 'tqdm': 'python3-tqdm',
               'PyYAML': 'python3-yaml', 'psutil': 'python3-psutil'}


def test_rosdep_installs_what_setup_py_requires():
    """The robot installs by ``rosdep install`` (README): package.xml names every need."""
    tree = ast.parse((ROOT / 'setup.py').read_text())
    required = next(ast.literal_eval(keyword.value) for node in ast.walk(tree)
                    if isinstance(node, ast.Call) for keyword in node.keywords
                    if keyword.arg == 'install_requires')
    assert sorted(required) == sorted(ROSDEP_KEYS)
    manifest = ElementTree.parse(ROOT / 'package.xml').getroot()
    declared = {element.text for element in manifest.iter('exec_depend')}
    missing = {key for key in ROSDEP_KEYS.values() if key} - declared
    assert not missing, sorted(missing)
