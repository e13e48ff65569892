#!/usr/bin/env python3
"""
Check the package's import graph: no circle, and the layers keep to their side.

Reads every module of ``lateral_line_estimator`` with ``ast`` (nothing is imported or
run) and collects the package-internal imports, the function-local ones included, so a
circle hidden behind an import inside a function is still found. An ``__init__.py``
that re-exports its submodules is a module like any other; importing
``package.module`` counts as an edge to that module only.

Rules (docs/README.md, "Where things are"):

- no import circle;
- library modules (everything but ``commands/`` and ``nodes/``) import neither
  ``commands`` nor ``nodes``;
- ``rclpy`` is imported only under ``nodes/``;
- ``driver`` and ``estimation`` import nothing from each other (the topics are their
  contract);
- the robot's path (``driver``, ``estimation``) imports no ``offline``, ``analysis`` or
  ``sim`` module, and never scikit-learn.

Run: ``python tools/import_graph.py`` prints the violations (exit 1) or "ok" (exit 0).
"""

import ast
from pathlib import Path
import sys

PACKAGE = 'lateral_line_estimator'
ROOT = Path(__file__).resolve().parents[1] / PACKAGE
#: Subpackages that run on the robot for every frame, and what they must not import.
ROBOT_PATH = ('driver', 'estimation')
OFFLINE_ONLY = ('offline', 'analysis', 'sim', 'commands', 'nodes')
ENTRY_POINTS = ('commands', 'nodes')


def module_name(path):
    """Return the dotted module name of a file under the package root."""
    parts = list(path.relative_to(ROOT.parent).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def imports_of(path, name, modules):
    """
    Return the modules one file imports, as (package-internal set, external set).

    ``name`` is the file's dotted module name, ``modules`` every module of the package
    (to tell ``from package import submodule`` from ``from module import name``).
    """
    tree = ast.parse(path.read_text(encoding='utf-8'), str(path))
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    internal, external = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                anchor = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(anchor + ([base] if base else []))
            # 'from pkg import sub' names the submodule when there is one.
            targets = [f'{base}.{alias.name}' if f'{base}.{alias.name}' in modules else base
                       for alias in node.names]
        else:
            continue
        for target in targets:
            (internal if target.split('.')[0] == PACKAGE else external).add(target)
    return internal - {name}, external


def graph():
    """Return ``{module: (internal imports, external imports)}`` of the whole package."""
    files = sorted(ROOT.rglob('*.py'))
    modules = {module_name(path) for path in files}
    return {module_name(path): imports_of(path, module_name(path), modules) for path in files}


def circles(edges):
    """Return every import circle found, as module lists whose first entry ends them too."""
    found, state, stack = [], {}, []

    def visit(node):
        state[node] = 'open'
        stack.append(node)
        for target in sorted(edges.get(node, ())):
            if state.get(target) == 'open':
                found.append(stack[stack.index(target):] + [target])
            elif target not in state:
                visit(target)
        stack.pop()
        state[node] = 'done'

    for node in sorted(edges):
        if node not in state:
            visit(node)
    return found


def layer(module):
    """Return the subpackage a module belongs to ('' for top-level modules)."""
    parts = module.split('.')
    return parts[1] if len(parts) > 2 else ''


def violations(modules=None):
    """Return every broken rule of the module docstring as one line each."""
    modules = graph() if modules is None else modules
    internal = {name: {target for target in imports[0] if target in modules}
                for name, imports in modules.items()}
    problems = [' -> '.join(circle) + ': an import circle' for circle in circles(internal)]
    for name, (targets, external) in sorted(modules.items()):
        own = layer(name)
        for target in sorted(targets):
            other = layer(target)
            if own not in ENTRY_POINTS and other in ENTRY_POINTS:
                problems.append(f'{name} imports {target}: library modules never import '
                                f'{other}/')
            if own in ROBOT_PATH and other in OFFLINE_ONLY:
                problems.append(f'{name} imports {target}: the robot path never imports '
                                f'{other}/')
            if {own, other} == set(ROBOT_PATH):
                problems.append(f'{name} imports {target}: driver/ and estimation/ only '
                                'meet through the topics')
        roots = {target.split('.')[0] for target in external}
        if 'rclpy' in roots and own != 'nodes':
            problems.append(f'{name} imports rclpy outside nodes/')
        if 'sklearn' in roots and own in ROBOT_PATH:
            problems.append(f'{name} imports scikit-learn on the robot path')
    return problems


def main():
    """Print the violations; return 1 if there are any."""
    problems = violations()
    print('\n'.join(problems) if problems else 'ok')
    return 1 if problems else 0


if __name__ == '__main__':
    sys.exit(main())
