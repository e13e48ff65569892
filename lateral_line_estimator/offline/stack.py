"""
Run one follower's whole stack as processes: virtual board, serial driver, estimator.

ROS-free process orchestration shared by ``lateral-line demo``, ``benchmarks/system.py``
and the system tests. Every program is started through its installed console script
(found next to ``sys.executable``, as ``ros2 run`` would find it), the nodes with
``--ros-args --params-file config/params.yaml`` and a namespace, each in its own process
group so that stopping it also stops anything it started (and, on Linux, with a
parent-death signal, so that none outlives a killed parent). Children always get
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and an explicit ``ROS_DOMAIN_ID``: nothing
leaves this host.

The board is started after the nodes, with ``--link``: the driver's ``port`` parameter
is that symlink, which it keeps retrying until the board creates it (as a udev symlink
appears when the STM32 is plugged in). The board's still-water lead-in then covers the
estimator's tare.
"""

import ctypes
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from lateral_line_estimator.paths import default_params_file, PACKAGE, share_directory

#: Seconds a child gets to exit after SIGINT, then after SIGTERM, before SIGKILL.
STOP_GRACE_S = 5.0
#: Seconds a hung child gets to write its stacks (SIGUSR1) before SIGKILL.
_STACK_DUMP_S = 0.5
#: Seconds a node may take to exit after SIGINT or SIGTERM (issue 16's shutdown goal).
EXIT_TIMEOUT_S = 3.0
#: Where a Python traceback starts in a log.
TRACEBACK = 'Traceback (most recent call last)'

#: prctl option that makes Linux signal a child when its parent dies.
_PR_SET_PDEATHSIG = 1
# Loaded before any fork: the child between fork and exec must not load libraries.
_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith('linux') else None


def _child_setup():
    """
    Run in the child before exec: SIGTERM it if its parent dies (even by SIGKILL).

    It also takes SIGINT's default action back: a parent started as a background job
    runs with SIGINT ignored, which its children would inherit, and then the SIGINT that
    stops them would be lost.
    """
    if _LIBC is not None:
        _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def console_script(name):
    """
    Return the path of the installed console script ``name``.

    A pip install (the venv) puts it next to the interpreter; colcon puts it in the
    package's ``lib/<package>/`` of the install prefix, where ``ros2 run`` looks.
    """
    candidates = [Path(sys.executable).with_name(name)]
    share = share_directory()
    if share.name == PACKAGE:
        candidates.append(share.parents[1] / 'lib' / PACKAGE / name)
    for path in candidates:
        if path.exists():
            return path
    raise FileNotFoundError(f'console script {name!r} not found in '
                            f'{[str(path.parent) for path in candidates]}; install the '
                            f'package (pip install -e . or colcon build)')


def ros_environment(domain_id, base=None):
    """Return a copy of ``base`` (default ``os.environ``) with local discovery on ``domain_id``."""
    environment = dict(os.environ if base is None else base)
    environment['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    environment['ROS_DOMAIN_ID'] = str(int(domain_id))
    # Children's logs should reach their log files as they happen.
    environment['PYTHONUNBUFFERED'] = '1'
    return environment


def parameter_text(value):
    """Return ``value`` as the YAML text of a ``-p name:=value`` command-line override."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(parameter_text(item) for item in value) + ']'
    return str(value)


def node_command(executable, namespace, params_file, parameters=None):
    """Return the argv that starts node ``executable`` in ``namespace`` with the YAML file."""
    command = [str(console_script(executable)), '--ros-args', '-r', f'__ns:={namespace}',
               '--params-file', str(params_file)]
    for name, value in (parameters or {}).items():
        command += ['-p', f'{name}:={parameter_text(value)}']
    return command


class ChildProcess:
    """One started program: its own process group, output to ``log_path``."""

    def __init__(self, name, command, environment, log_path):
        self.name = name
        self.command = [str(part) for part in command]
        self.log_path = Path(log_path)
        self._log = open(self.log_path, 'wb')
        self.process = subprocess.Popen(self.command, env=environment, stdin=subprocess.DEVNULL,
                                        stdout=self._log, stderr=subprocess.STDOUT,
                                        start_new_session=True,
                                        preexec_fn=_child_setup)

    @property
    def pid(self):
        """Return the process id."""
        return self.process.pid

    def running(self):
        """Return True while the process has not exited."""
        return self.process.poll() is None

    def log_text(self):
        """Return what the process has written so far."""
        return self.log_path.read_text(errors='replace')

    def signal_group(self, signum):
        """Send ``signum`` to the process group (nothing if it is gone)."""
        try:
            os.killpg(self.process.pid, signum)
        except ProcessLookupError:
            pass

    def stop(self, grace_s=STOP_GRACE_S):
        """Stop the process group (SIGINT, then SIGTERM, then SIGKILL); return the exit code."""
        return stop_children([self], grace_s)[self.name]

    def close_log(self):
        """Close the log file (after the process has exited)."""
        self._log.close()


def stop_children(children, grace_s=STOP_GRACE_S):
    """
    Stop several children together; return {name: exit code}.

    All get SIGINT (a node's clean shutdown), the survivors SIGTERM after ``grace_s``,
    then SIGUSR1 (a node writes its threads' stacks to its log: where it hung) and
    SIGKILL; their process groups are killed last, so nothing they started stays.
    """
    for signum in (signal.SIGINT, signal.SIGTERM):
        running = [child for child in children if child.running()]
        for child in running:
            child.signal_group(signum)
        deadline = time.monotonic() + grace_s
        while any(child.running() for child in running) and time.monotonic() < deadline:
            time.sleep(0.02)
    hung = [child for child in children if child.running()]
    for child in hung:
        child.process.send_signal(signal.SIGUSR1)
    if hung:
        time.sleep(_STACK_DUMP_S)
    for child in children:
        if child.running():
            child.signal_group(signal.SIGKILL)
            child.process.wait()
        child.signal_group(signal.SIGKILL)
        child.close_log()
    return {child.name: child.process.returncode for child in children}


def start_stop_plan(cycles):
    """
    Return (signal, lose the port first) of each start-stop cycle.

    SIGINT and SIGTERM alternate and every third cycle loses its port first, so six
    cycles hold every combination.
    """
    return [(signal.SIGINT if index % 2 == 0 else signal.SIGTERM, index % 3 == 2)
            for index in range(cycles)]


def signal_and_time(children, signum, timeout_s=EXIT_TIMEOUT_S):
    """
    Send ``signum`` to the children's process groups at once; return how each exited.

    Returns {name: (exit code, seconds from the signal to the exit)}; a child still
    running after ``timeout_s`` gives (None, None) and is left running, for the caller's
    :func:`stop_children` (which logs its stacks).
    """
    start = time.monotonic()
    for child in children:
        child.signal_group(signum)
    exits = {}
    while len(exits) < len(children) and time.monotonic() - start <= timeout_s:
        for child in children:
            if child.name not in exits and not child.running():
                exits[child.name] = (child.process.returncode, time.monotonic() - start)
        time.sleep(0.005)
    return {child.name: exits.get(child.name, (None, None)) for child in children}


class FollowerStack:
    """
    One follower: ``virtual_stm32`` -> ``serial_driver`` -> ``estimator`` in ``namespace``.

    ``work_dir`` holds the board's symlink and every child's log. ``driver_parameters``
    and ``estimator_parameters`` are ``-p`` overrides on top of ``params_file``;
    ``models_dir`` sets the estimator's bundle. Use :meth:`start_nodes`, then
    :meth:`start_board`; :meth:`stop` (or leaving the ``with`` block) stops everything.
    """

    def __init__(self, namespace, work_dir, domain_id, models_dir, params_file=None,
                 driver_parameters=None, estimator_parameters=None):
        self.namespace = namespace
        self.work_dir = Path(work_dir)
        self.work_dir.mkdir(parents=True, exist_ok=True)
        self.environment = ros_environment(domain_id)
        self.params_file = Path(params_file or default_params_file())
        self.link = self.work_dir / 'board'
        self.driver_parameters = {'port': str(self.link), **(driver_parameters or {})}
        self.estimator_parameters = {'models_dir': str(models_dir),
                                     **(estimator_parameters or {})}
        self.children = {}

    def _start(self, name, command):
        self.children[name] = ChildProcess(name, command, self.environment,
                                           self.work_dir / f'{name}.log')
        return self.children[name]

    def start_nodes(self):
        """Start the serial driver and the estimator; return them."""
        return (self._start('serial_driver', node_command(
                    'serial_driver', self.namespace, self.params_file, self.driver_parameters)),
                self._start('estimator', node_command(
                    'estimator', self.namespace, self.params_file, self.estimator_parameters)))

    def start_board(self, options, wait_s=10.0):
        """
        Start the board with ``options`` (``virtual_stm32`` arguments) on the stack's link.

        With ``wait_s`` > 0, return once its pseudo-terminal exists (the first line it
        prints); with 0 at once, and :meth:`board_started` tells.
        """
        board = self._start('board', [console_script('virtual_stm32'), '--link',
                                      str(self.link), *options])
        deadline = time.monotonic() + wait_s
        while wait_s > 0 and not self.board_started():
            if time.monotonic() > deadline:
                raise RuntimeError(f'virtual_stm32 did not start in {wait_s:g} s: '
                                   f'{board.log_text()[-2000:]}')
            time.sleep(0.01)
        return board

    def board_started(self):
        """Return True once the board has printed its pseudo-terminal; raise if it died."""
        board = self.children['board']
        if board.log_text().strip():
            return True
        if not board.running():
            raise RuntimeError(f'virtual_stm32 exited: {board.log_text()[-2000:]}')
        return False

    def failed(self):
        """Return {name: log tail} of the children that exited although not stopped."""
        return {name: child.log_text()[-2000:] for name, child in self.children.items()
                if not child.running()}

    def wait_for_log(self, name, text, timeout_s):
        """Wait until child ``name`` has logged ``text``; raise RuntimeError after timeout_s."""
        child = self.children[name]
        deadline = time.monotonic() + timeout_s
        while text not in child.log_text():
            if time.monotonic() > deadline or not child.running():
                raise RuntimeError(f'{name} did not log {text!r} in {timeout_s:g} s: '
                                   f'{child.log_text()[-2000:]}')
            time.sleep(0.02)

    def lose_port(self, timeout_s=10.0):
        """Stop the board (the cable goes) and wait until the driver logs the lost port."""
        stop_children([self.children['board']])
        self.wait_for_log('serial_driver', f'serial port {self.link} lost', timeout_s)

    def start_stop_cycle(self, signum, lose_port, estimates_flowing, board_options=(),
                         timeout_s=EXIT_TIMEOUT_S, startup_s=60.0,
                         stop_nodes=signal_and_time):
        """
        Start the stack, wait for estimates, then stop both nodes with ``signum``.

        ``estimates_flowing()`` says when the estimator's output arrives (the caller
        listens); with ``lose_port`` the board is stopped first and the driver's lost-port
        message awaited. ``stop_nodes(children, signum, timeout_s)`` signals the two
        nodes (default :func:`signal_and_time`, whose {node: (exit code, seconds)} is
        returned; a wrapper may look at a hung node before it is stopped). Everything is
        stopped afterwards (a hung node's log then holds its Python stacks).
        """
        try:
            self.start_nodes()
            self.start_board(board_options, wait_s=startup_s)
            deadline = time.monotonic() + startup_s
            while not estimates_flowing():
                if self.failed() or time.monotonic() > deadline:
                    raise RuntimeError(f'no estimates in {startup_s:g} s: {self.failed()}')
                time.sleep(0.02)
            if lose_port:
                self.lose_port()
            return stop_nodes([self.children['serial_driver'], self.children['estimator']],
                              signum, timeout_s)
        finally:
            self.stop()

    def stop(self):
        """Stop the board first (the driver sees the cable go), then the nodes; return codes."""
        codes = {}
        if 'board' in self.children:
            codes.update(stop_children([self.children['board']]))
        codes.update(stop_children([child for name, child in self.children.items()
                                    if name != 'board']))
        return codes

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.stop()
