"""Progress bars go to terminals only: a log file or a pipe gets no bar (issue 17 item 10)."""

import fcntl
import os
import pty
import struct
import subprocess
import sys
import termios

SIMULATE = ['-m', 'lateral_line_estimator.cli', 'simulate', '--experiment', 'alpha',
            '--recordings', '1', '--samples', '60', '--lead-in-s', '1', '--warmup-s', '1']


def test_simulate_draws_no_bar_into_a_pipe_and_one_on_a_terminal(tmp_path):
    piped = subprocess.run([sys.executable, *SIMULATE, '--out', str(tmp_path / 'piped')],
                           capture_output=True, text=True, timeout=120)
    assert piped.returncode == 0, piped.stderr
    assert 'recording/s' not in piped.stderr and '%|' not in piped.stderr, piped.stderr
    assert 'alpha.csv' in piped.stderr + piped.stdout  # the per-file line still comes
    # The same command on a pseudo-terminal draws its bar.
    master, slave = pty.openpty()
    # A terminal of 0 columns (a fresh pty's size) would get an empty bar.
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack('HHHH', 24, 100, 0, 0))
    process = subprocess.Popen([sys.executable, *SIMULATE, '--out', str(tmp_path / 'tty')],
                               stdout=slave, stderr=slave)
    os.close(slave)
    output = b''
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        output += chunk
    assert process.wait(timeout=120) == 0
    os.close(master)
    assert b'%|' in output, output
