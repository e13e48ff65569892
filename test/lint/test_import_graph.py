"""tools/import_graph.py over the package: no import circle, every layer on its side."""

import pytest
from support.scripts import load_script


@pytest.fixture(scope='module')
def import_graph():
    return load_script('tools/import_graph.py')


def test_the_package_keeps_every_rule(import_graph):
    assert import_graph.violations() == []


def test_the_driver_and_the_estimator_are_both_read(import_graph):
    modules = import_graph.graph()
    internal = modules['lateral_line_estimator.nodes.estimator_node'][0]
    assert 'lateral_line_estimator.estimation.estimator' in internal
    assert 'lateral_line_estimator.driver.serial_link' in \
        modules['lateral_line_estimator.nodes.serial_driver'][0]


def test_a_circle_behind_a_function_local_import_is_found(import_graph, tmp_path):
    hidden = tmp_path / 'late.py'
    hidden.write_text('def f():\n    from lateral_line_estimator.offline import training\n')
    internal, _ = import_graph.imports_of(hidden, 'lateral_line_estimator.late',
                                          {'lateral_line_estimator.offline.training'})
    assert internal == {'lateral_line_estimator.offline.training'}
    edges = {'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}
    assert import_graph.circles(edges) == [['a', 'b', 'c', 'a']]


def test_each_rule_is_reported(import_graph):
    name = 'lateral_line_estimator.{}'.format
    modules = {
        name('driver.protocol'): ({name('estimation.features')}, set()),
        name('estimation.features'): ({name('offline.training')}, {'sklearn.tree'}),
        name('offline.training'): ({name('commands.train')}, {'rclpy'}),
        name('commands.train'): (set(), set()),
    }
    problems = '\n'.join(import_graph.violations(modules))
    assert 'only meet through the topics' in problems
    assert 'the robot path never imports offline/' in problems
    assert 'scikit-learn on the robot path' in problems
    assert 'library modules never import commands/' in problems
    assert 'rclpy outside nodes/' in problems
