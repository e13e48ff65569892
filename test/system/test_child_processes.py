"""system.ChildProcess / stop_children: how the demo and the tests stop what they start."""

import signal
import sys
import time

from lateral_line_estimator.offline.stack import ChildProcess, stop_children

POLITE = ('import time\n'
          'print("ready", flush=True)\n'
          'try:\n'
          '    time.sleep(60)\n'
          'except KeyboardInterrupt:\n'
          '    raise SystemExit(0)\n')
#: Ignores SIGINT and SIGTERM, and dumps its stack on SIGUSR1 as the nodes do.
HUNG = ('import faulthandler, signal, time\n'
        'faulthandler.register(signal.SIGUSR1, all_threads=True)\n'
        'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
        'signal.signal(signal.SIGTERM, signal.SIG_IGN)\n'
        'print("ready", flush=True)\n'
        'def stuck_in_shutdown():\n'
        '    while True:\n'
        '        time.sleep(0.01)\n'
        'stuck_in_shutdown()\n')


def started(name, code, tmp_path):
    """Start ``python -c code``; return the ChildProcess once it has printed 'ready'."""
    child = ChildProcess(name, [sys.executable, '-c', code], None, tmp_path / f'{name}.log')
    deadline = time.monotonic() + 10.0
    while 'ready' not in child.log_text():
        assert time.monotonic() < deadline, child.log_text()
        time.sleep(0.02)
    return child


def test_a_child_that_exits_on_sigint_gives_its_exit_code(tmp_path):
    child = started('polite', POLITE, tmp_path)
    assert stop_children([child], grace_s=5.0) == {'polite': 0}


def test_a_child_that_ignores_sigint_and_sigterm_shows_its_stack_before_sigkill(tmp_path):
    child = started('hung', HUNG, tmp_path)
    assert stop_children([child], grace_s=0.2) == {'hung': -signal.SIGKILL}
    assert 'stuck_in_shutdown' in child.log_text()
