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
