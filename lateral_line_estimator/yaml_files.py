"""
YAML files of the package (schedules, simulator constants, node parameters), read safely.

Every reader goes through :func:`load_yaml`, so a malformed file is one line naming the
file, the problem and where, never PyYAML's multi-line traceback.
"""

import yaml


def load_yaml(stream, path):
    """
    Return ``yaml.safe_load(stream)``; malformed YAML raises a one-line ``ValueError``.

    PyYAML's own message spans several lines with context; the line and column of the
    problem are what a user needs.
    """
    try:
        return yaml.safe_load(stream)
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(error, 'problem', None) or type(error).__name__
        raise ValueError(f'{path}: not valid YAML ({problem}{where})') from None
