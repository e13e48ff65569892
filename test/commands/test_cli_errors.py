"""The command lines' bad input: one line, exit code 1; long runs stop cleanly (issue 19)."""

import re
import signal
import subprocess
import sys

from lateral_line_estimator import cli
from lateral_line_estimator.offline.bagio import BagReader
import pytest
from support.processes import default_sigint


def one_error_line(capsys):
    """Return the only 'error:' line of standard error (tqdm may add progress lines)."""
    error = capsys.readouterr().err
    lines = [line for line in error.splitlines() if 'error:' in line]
    assert len(lines) == 1 and 'Traceback' not in error, error
    return lines[0]


@pytest.mark.parametrize('duration', ['inf', '1e9', '-5', 'nan'])
def test_record_refuses_an_absurd_duration(tmp_path, capsys, duration):
    out = tmp_path / 'bag'
    assert cli.main(['record', '--out', str(out), '--state', 'alpha=0.1',
                     '--duration', duration]) == 1
    assert '--duration must be a number of seconds in (0, 10800]' in one_error_line(capsys)
    assert not out.exists()


def test_record_warns_when_the_bag_holds_no_pressure_message(tmp_path, capsys):
    assert cli.main(['record', '--out', str(tmp_path / 'deep'), '--state', 'd=5',
                     '--duration', '6']) == 0
    assert 'holds no pressure message' in capsys.readouterr().err
    assert cli.main(['record', '--out', str(tmp_path / 'fine'), '--duration', '6']) == 0
    assert 'no pressure message' not in capsys.readouterr().err


@pytest.mark.parametrize('text, problem', [
    ('steps: [ {duration_s: 1\n', 'not valid YAML'),
    ('lead_in_s: 0\nsteps:\n  - {duration_s: 0}\n', 'holds no sample'),
    ('steps:\n  - {duration_s: .inf}\n', 'finite number'),
    ('steps:\n  - {duration_s: 2, flow_on: "no"}\n', 'flow_on must be true or false'),
])
def test_bad_schedules_are_one_line(tmp_path, capsys, text, problem):
    schedule = tmp_path / 'schedule.yaml'
    schedule.write_text(text)
    assert cli.main(['record', '--out', str(tmp_path / 'bag'), '--schedule',
                     str(schedule)]) == 1
    line = one_error_line(capsys)
    assert str(schedule) in line and problem in line


def test_malformed_simulator_config_is_one_line(tmp_path, capsys):
    config = tmp_path / 'sim.yaml'
    config.write_text('noise: [1, 2\n')
    assert cli.main(['simulate', '--experiment', 'alpha', '--out', str(tmp_path / 'data'),
                     '--config', str(config)]) == 1
    assert f'{config}: not valid YAML' in one_error_line(capsys)


@pytest.mark.parametrize('option', [['--duration-s', '-5'], ['--duration-s', 'inf'],
                                    ['--rate-hz', '0'], ['--domain-id', '999']])
def test_demo_refuses_bad_arguments_before_starting_anything(capsys, option):
    assert cli.main(['demo', *option]) == 1
    assert option[0] in one_error_line(capsys)


def test_record_process_stops_cleanly_on_sigint(tmp_path):
    out = tmp_path / 'bag'
    process = subprocess.Popen(
        [sys.executable, '-m', 'lateral_line_estimator.cli', 'record', '--out', str(out),
         '--state', 'alpha=0.1', '--duration', '1200'],
        stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, preexec_fn=default_sigint)
    # tqdm redraws with carriage returns: read characters until frames are written.
    seen = ''
    while not re.search(r'\| [1-9][0-9]*/60000', seen) and process.poll() is None:
        seen += process.stderr.read(1)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 130, stderr
    assert 'interrupted' in stderr and 'Traceback' not in stderr
    with BagReader(out) as bag:
        kinds = {message[0] for message in bag.lateral_line_messages()}
    assert kinds == {'pressure', 'imu', 'truth', 'flow_on'}
