"""
The node reference in docs/ matches the nodes: parameter tables and diagnostics keys.

Each node's parameter table lists its parameters in declaration order with their
defaults, ranges and run-time flag; each diagnostics section names every key the node
publishes, and no other.
"""

from pathlib import Path
import re

from lateral_line_estimator.driver.serial_link import LinkSettings, SerialLink
from lateral_line_estimator.estimation.settings import DEFAULTS, ESTIMATOR_PARAMETERS
from lateral_line_estimator.nodes import bag_replay, ground_truth, serial_driver
import pytest

from support.ros_graph import EstimateCollector, side_node, start_estimator, wait_for

DOCS = Path(__file__).resolve().parents[2] / 'docs'
#: A number in a table cell: digits with thousands commas, a sign, a decimal part.
_NUMBER = re.compile(r'-?[\d,]*\d(?:\.\d+)?')
_COUNTS = {'nine': 9}
#: A name in backticks: a key, a parameter, a flag.
_CODE = re.compile(r'`([a-z_0-9]+)`')
_PARENTHESES = re.compile(r'\([^()]*\)')


def parameter_table(doc):
    """Return {name: {column: cell}} of the table in ``doc`` headed ``| parameter |``."""
    lines = (DOCS / doc).read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith('| parameter |'))
    columns = [cell.strip() for cell in lines[start].strip('|').split('|')]
    rows = {}
    for line in lines[start + 2:]:
        if not line.startswith('|'):
            break
        cells = [cell.strip() for cell in line.strip('|').split('|')]
        rows[cells[0].strip('`')] = dict(zip(columns, cells))
    return rows


def numbers(cell):
    return [float(text.replace(',', '')) for text in _NUMBER.findall(cell)]


def documents_default(cell, default):
    """Return True when ``cell`` (a table's default column) states ``default``."""
    if isinstance(default, bool):
        return cell.strip('`') == str(default).lower()
    if isinstance(default, (int, float)):
        return numbers(cell)[:1] == [float(default)]
    if isinstance(default, str):
        return cell.strip('`') == (default or "''") or (not default and '(required)' in cell)
    if not default:
        return cell.startswith('[]') or cell.strip('`') == '[]'
    repeated = re.fullmatch(r'(\w+) times (\S+)', cell)
    if repeated:  # one value per sensor, such as the nine pressure variances
        count, value = repeated.groups()
        return _COUNTS.get(count) == len(default) and set(default) == {float(value)}
    return numbers(cell) == [float(value) for value in default]


def node_parameters(node):
    if node == 'estimator':
        return [(info.name, getattr(DEFAULTS, info.name), info.bounds, info.runtime)
                for info in ESTIMATOR_PARAMETERS]
    module = {'serial_driver': serial_driver, 'bag_replay': bag_replay,
              'ground_truth': ground_truth}[node]
    return [(parameter.name, parameter.default, parameter.bounds, parameter.runtime)
            for parameter in module.PARAMETERS]


@pytest.mark.parametrize('node, doc', [('estimator', 'estimator.md'),
                                       ('serial_driver', 'driver.md'),
                                       ('bag_replay', 'bags.md'),
                                       ('ground_truth', 'datasets.md')])
def test_the_docs_table_matches_the_declared_parameters(node, doc):
    table = parameter_table(doc)
    declared = node_parameters(node)
    assert list(table) == [name for name, *_ in declared]
    for name, default, bounds, runtime in declared:
        row = table[name]
        assert documents_default(row['default'], default), (name, row['default'], default)
        if bounds is not None:
            assert numbers(row['range']) == [float(bound) for bound in bounds], (name, row)
        if 'at run time' in row:
            assert (row['at run time'] == '**applied**') == runtime, (name, row)


@pytest.mark.parametrize('cell, default, documented', [
    ('0.5', 0.5, True), ('0.05', 0.5, False), ('100,000', 100000, True),
    ('`median`', 'median', True), ("`''`", '', True), ('`x`', 'y', False),
    ('true', True, True), ('false', True, False), ('[] (all)', [], True),
    ('nine times 1.44', [1.44] * 9, True), ('nine times 1.2', [1.44] * 9, False),
])
def test_a_default_cell_is_read_as_written(cell, default, documented):
    assert documents_default(cell, default) == documented


def documented_keys(doc, start, end):
    """
    Return the backticked names of ``doc`` between the texts ``start`` and ``end``.

    Parenthesised text is left out: it explains a key (its values, its unit).
    """
    text = (DOCS / doc).read_text()
    section = text[text.index(start):]
    return set(_CODE.findall(_PARENTHESES.sub('', section[:section.index(end)])))


def test_the_driver_docs_name_every_diagnostics_key(tmp_path):
    link = SerialLink(LinkSettings(port=str(tmp_path / 'no_board')), lambda readings: None)
    statuses = serial_driver.driver_statuses('/serial_driver', link.status(), None, 0.0)
    link_keys, sensor_keys = (set(status['values']) for status in statuses)
    assert documented_keys('driver.md', 'Values: `port`', '- `<node>: pressure') == link_keys
    assert documented_keys('driver.md', 'Values: `stuck_now`', '## ') == sensor_keys


def test_the_estimator_docs_name_every_diagnostics_key(graph, small_bundle):
    collector = EstimateCollector(side_node(graph, 'docs_collector'))
    start_estimator(graph, small_bundle)
    assert wait_for(collector.estimator_values)
    keys = documented_keys('estimator.md', 'Keys: `frames_complete`', 'An aggregator')
    assert keys == set(collector.estimator_values())
