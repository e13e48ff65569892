"""Every ``lateral-line`` command line shown in the docs parses: its options and values exist."""

import contextlib
import io
from pathlib import Path
import re
import shlex
import subprocess

from lateral_line_estimator.cli import build_parser
import pytest

ROOT = Path(__file__).resolve().parents[2]
#: An indented code line that runs the command, as the Markdown files show it.
_COMMAND = re.compile(r'^ {4,}(?:time )?(?:\.venv/bin/)?lateral-line (?P<arguments>.*)$')
#: A shell loop over values (``for N in 0 100 500; do``): its commands use ``$N``.
_LOOP = re.compile(r'^ {4,}for (?P<name>\w+) in (?P<first>\S+)')


def documented_commands():
    """Return ``(file:line, argv)`` of each command line in the tracked Markdown files."""
    tracked = subprocess.run(['git', 'ls-files', '*.md'], cwd=ROOT, check=True,
                             capture_output=True, text=True).stdout.split()
    commands = []
    for name in tracked:
        lines = (ROOT / name).read_text().splitlines()
        variables = {}
        for number, line in enumerate(lines, 1):
            loop = _LOOP.match(line)
            if loop:
                variables[loop['name']] = loop['first']
            match = _COMMAND.match(line)
            if match is None:
                continue
            text, following = match['arguments'], number
            while text.rstrip().endswith('\\'):  # a command continued on the next line
                text = text.rstrip()[:-1] + ' ' + lines[following]
                following += 1
            for variable, value in variables.items():
                text = text.replace(f'${{{variable}}}', value).replace(f'${variable}', value)
            argv = shlex.split(text, comments=True)
            if '>' in argv:  # output redirected
                argv = argv[:argv.index('>')]
            # A synopsis ([--out DIR], (--a | --b)) shows the form, not a command to run.
            if not any(mark in text for mark in ('[', '(', ' | ')):
                commands.append((f'{name}:{number}', argv))
    return commands


COMMANDS = documented_commands()


def test_the_docs_show_commands_of_every_kind():
    shown = {argv[0] for _, argv in COMMANDS}
    assert {'simulate', 'analyze', 'train', 'evaluate', 'record', 'mix', 'bench'} <= shown


@pytest.mark.parametrize('where, argv', COMMANDS, ids=[where for where, _ in COMMANDS])
def test_a_documented_command_parses(where, argv):
    errors = io.StringIO()
    try:
        with contextlib.redirect_stderr(errors), contextlib.redirect_stdout(io.StringIO()):
            build_parser().parse_args(argv)
    except SystemExit as stop:
        if stop.code == 0:  # --help
            return
        pytest.fail(f'{where}: lateral-line {shlex.join(argv)}\n{errors.getvalue()}')


def test_a_wrong_option_is_caught():
    errors = io.StringIO()
    with pytest.raises(SystemExit), contextlib.redirect_stderr(errors):
        build_parser().parse_args(['simulate', '--experiment', 'all', '--out', 'x', '--sed', '1'])
    assert 'unrecognized arguments' in errors.getvalue()
