#!/usr/bin/env python3
"""
Fuzz the serial driver: random valid-CRC frames through real pseudo-terminals.

    .venv/bin/python tools/fuzz_driver.py [--duration-s 60] [--seed 0] [--rate-hz 100]
        [--formats binary csv] [--json]

For each frame format one real ``serial_driver`` process (started as ``ros2 run``
would) reads a pseudo-terminal. A writer thread per format sends ``--rate-hz`` frames a
second for ``--duration-s`` seconds: most carry random field values under a correct
CRC (binary: every payload byte random; CSV: every field drawn from numbers, huge digit
strings, ``1_0_1``, ``nan``, ``1e308``, signs, blanks and junk), some are plain garbage
bytes, and every fifth is a valid "canary" frame. A collector node subscribes to each
driver's topics. The run passes (exit code 0) when, for every format, the driver process
is still alive, every whole second after the first canary brought at least one
``pressure/p0`` message, at least 90 % of the canaries were published, and every
published value is finite and inside the driver's ranges; the report gives the figures
and the driver's diagnostics counters. Discovery stays on this host
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) on ``--domain-id``.
"""

import argparse
import binascii
import json
import math
import os
from pathlib import Path
import random
import signal
import struct
import subprocess
import sys
import threading
import time
import tty
import uuid

from lateral_line_estimator.driver.protocol import encode, Frame, PAYLOAD_BYTES, SYNC, VERSION
from lateral_line_estimator.driver.readings import ACCEL_NORM_RANGE_MPS2, PRESSURE_RANGE_PA

#: Share of the frames that are valid canaries, and of garbage bursts.
CANARY_EVERY = 5
GARBAGE_SHARE = 0.05
#: CSV field texts the fuzzer draws from besides plain numbers.
STRANGE_FIELDS = ('', ' ', '-', '+1', '1_0_1_3_2_5', 'nan', 'NaN', 'inf', '-inf', '1e308',
                  '-1e300', '0x10', '1.2.3', '١٢٣', '9' * 330, str(10 ** 30), '-0', '00000001',
                  '4294967296', '65536', '-32769', '32.768', '1e-9', 'LL', '*', ',')
#: How the canaries look: valid values, P0 in this band (Pa) marks them. Their pressures
#: change from frame to frame, or the driver would rightly call the sensors stuck.
CANARY_P0_PA = (99_000, 99_100)


#: P0 of the valid frames the fuzzer mutates, Pa: outside the canaries' band.
MUTATED_P0_PA = 102_000


def canary(seq, p0_pa=CANARY_P0_PA[0]):
    """Return a valid frame whose P0 in :data:`CANARY_P0_PA` marks it as a canary."""
    step = seq % (CANARY_P0_PA[1] - CANARY_P0_PA[0])
    return Frame(seq & 0xFFFF, (seq * 10_000) & 0xFFFFFFFF,
                 (p0_pa + step,) + tuple(101_000 + 10 * k + step for k in range(8)),
                 (21.5,) * 9, (0.1, -0.2, 9.81), (0.01, 0.0, -0.01), 0)


def random_binary(rng):
    """
    Return an 80-byte frame with random field values under a correct CRC.

    Half are random payload bytes; half a valid frame with 1 to 4 random byte runs
    overwritten, so that some pass every check and are published.
    """
    if rng.random() < 0.5:
        payload = rng.randbytes(PAYLOAD_BYTES)
    else:
        payload = bytearray(encode(canary(rng.randrange(1 << 16), MUTATED_P0_PA), 'binary')[4:-2])
        for _ in range(rng.randint(1, 4)):
            start = rng.randrange(PAYLOAD_BYTES)
            run = rng.randbytes(min(rng.randint(1, 4), PAYLOAD_BYTES - start))
            payload[start:start + len(run)] = run
    body = bytes([VERSION, PAYLOAD_BYTES]) + bytes(payload)
    return SYNC + body + struct.pack('<H', binascii.crc_hqx(body, 0xFFFF))


def _random_field(rng):
    roll = rng.random()
    if roll < 0.4:
        return str(rng.randint(-10 ** rng.randint(0, 12), 10 ** rng.randint(0, 12)))
    if roll < 0.7:
        return f'{rng.uniform(-1e3, 1e3):.{rng.randint(0, 8)}f}'
    return rng.choice(STRANGE_FIELDS)


def random_csv(rng):
    """
    Return one CSV frame line of random fields with a correct CRC.

    Half are random fields (sometimes a wrong count); half a valid frame with 1 to 3
    fields replaced, so that some pass every check and are published.
    """
    if rng.random() < 0.5:
        count = 27 if rng.random() < 0.9 else rng.randint(0, 40)
        fields = ['LL', '1' if rng.random() < 0.95 else _random_field(rng)]
        fields += [_random_field(rng) for _ in range(count)]
    else:
        line = encode(canary(rng.randrange(1 << 16), MUTATED_P0_PA), 'csv').decode('ascii')
        fields = line[1:line.rindex('*')].split(',')
        for _ in range(rng.randint(1, 3)):
            fields[rng.randrange(2, len(fields))] = _random_field(rng)
    body = ','.join(fields).encode('utf-8')
    return b'$' + body + f'*{binascii.crc_hqx(body, 0xFFFF):04X}\r\n'.encode('ascii')


class Writer(threading.Thread):
    """Writes fuzzed frames and canaries to one pty at a fixed rate."""

    def __init__(self, master, frame_format, rate_hz, duration_s, seed):
        super().__init__(daemon=True)
        self.master, self.frame_format = master, frame_format
        self.rate_hz, self.duration_s = rate_hz, duration_s
        self.rng = random.Random(seed)
        self.sent = {'canaries': 0, 'fuzzed': 0, 'garbage': 0}
        self.first_canary_s = None

    def run(self):
        start = time.monotonic()
        count = int(self.duration_s * self.rate_hz)
        for index in range(count):
            if index % CANARY_EVERY == 0:
                data = encode(canary(index), self.frame_format)
                self.sent['canaries'] += 1
                if self.first_canary_s is None:
                    self.first_canary_s = time.monotonic()
            elif self.rng.random() < GARBAGE_SHARE:
                data = self.rng.randbytes(self.rng.randint(1, 200))
                self.sent['garbage'] += 1
            else:
                data = (random_binary if self.frame_format == 'binary' else random_csv)(self.rng)
                self.sent['fuzzed'] += 1
            os.write(self.master, data)
            time.sleep(max(0.0, start + (index + 1) / self.rate_hz - time.monotonic()))


def open_pty():
    """Return (master fd, slave path) of a raw pseudo-terminal."""
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    os.close(slave)
    return master, path


def start_driver(namespace, port, frame_format, environment, log_path):
    """Start the serial_driver node as its own process."""
    log = open(log_path, 'wb')
    return subprocess.Popen(
        [sys.executable, '-m', 'lateral_line_estimator.nodes.serial_driver', '--ros-args',
         '-r', f'__ns:={namespace}', '-p', f'port:={port}', '-p', f'frame_format:={frame_format}',
         '-p', 'diagnostics_period_s:=0.5'], env=environment, stderr=log, stdout=log)


class Watch:
    """What the driver in ``namespace`` published: p0 times, canaries, bad values, diagnostics."""

    def __init__(self, namespace):
        self.namespace = namespace
        self.p0_times, self.canaries, self.bad_values = [], 0, []
        self.imu_messages, self.link = 0, {}
        self.lock = threading.Lock()

    def pressure(self, message):
        value = message.fluid_pressure
        with self.lock:
            self.p0_times.append(time.monotonic())
            self.canaries += CANARY_P0_PA[0] <= value < CANARY_P0_PA[1]
            if not PRESSURE_RANGE_PA[0] <= value <= PRESSURE_RANGE_PA[1]:
                self.bad_values.append(('pressure', value))

    def imu(self, message):
        a, w = message.linear_acceleration, message.angular_velocity
        values = (a.x, a.y, a.z, w.x, w.y, w.z)
        norm = math.sqrt(a.x * a.x + a.y * a.y + a.z * a.z)
        with self.lock:
            self.imu_messages += 1
            if not (all(map(math.isfinite, values))
                    and ACCEL_NORM_RANGE_MPS2[0] <= norm <= ACCEL_NORM_RANGE_MPS2[1]):
                self.bad_values.append(('imu', values))

    def diagnostics(self, message):
        # Every driver reports on the absolute /diagnostics, named by its namespace.
        for status in message.status:
            if status.name == f'{self.namespace}/serial_driver: serial link':
                with self.lock:
                    self.link = {item.key: item.value for item in status.values}


def silent_seconds(times, start_s, end_s):
    """Return how many whole seconds in [start_s, end_s) saw no message."""
    seconds = int(end_s - start_s)
    heard = {int(t - start_s) for t in times if start_s <= t < start_s + seconds}
    return seconds - len(heard)


def main(argv=None):
    """Run the fuzzer; print the report; return 0 if every driver kept publishing."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration-s', type=float, default=60.0)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--rate-hz', type=float, default=100.0)
    parser.add_argument('--formats', nargs='+', choices=('binary', 'csv'),
                        default=['binary', 'csv'])
    parser.add_argument('--domain-id', type=int,
                        default=int(os.environ.get('ROS_DOMAIN_ID', '0')))
    parser.add_argument('--log-dir', type=Path, default=Path('/tmp'))
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args(argv)
    if not (0 < args.duration_s <= 3600 and 0 < args.rate_hz <= 2000):
        parser.error('--duration-s must be in (0, 3600] and --rate-hz in (0, 2000]')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    # rclpy after the environment: discovery reads it at init.
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import FluidPressure, Imu

    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    rclpy.init()
    node = rclpy.create_node(f'fuzz_watch_{uuid.uuid4().hex[:8]}')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinning = threading.Event()

    def spin():
        while not spinning.is_set():
            executor.spin_once(timeout_sec=0.05)

    runs = {}
    try:
        for frame_format in args.formats:
            namespace = f'/fuzz{uuid.uuid4().hex[:10]}'
            master, port = open_pty()
            watch = Watch(namespace)
            node.create_subscription(FluidPressure, f'{namespace}/pressure/p0',
                                     watch.pressure, qos)
            node.create_subscription(Imu, f'{namespace}/imu/data_raw', watch.imu, qos)
            node.create_subscription(DiagnosticArray, '/diagnostics', watch.diagnostics, 10)
            log_path = args.log_dir / f'fuzz_driver_{frame_format}_{os.getpid()}.log'
            driver = start_driver(namespace, port, frame_format, dict(os.environ), log_path)
            runs[frame_format] = {'master': master, 'watch': watch, 'driver': driver,
                                  'log': log_path}
        threading.Thread(target=spin, daemon=True).start()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not all(
                run['watch'].link.get('port_state') == 'open' for run in runs.values()):
            time.sleep(0.1)
        time.sleep(0.5)  # let the data subscriptions match too
        for seed, (frame_format, run) in enumerate(runs.items(), start=args.seed):
            run['writer'] = Writer(run['master'], frame_format, args.rate_hz, args.duration_s,
                                   seed)
            run['writer'].start()
        for run in runs.values():
            run['writer'].join()
        end_s = time.monotonic()
        time.sleep(1.5)  # the last messages and one more diagnostics report
        report, passed = {}, True
        for frame_format, run in runs.items():
            watch, writer = run['watch'], run['writer']
            alive = run['driver'].poll() is None
            with watch.lock:
                silent = silent_seconds(watch.p0_times, writer.first_canary_s, end_s)
                figures = {
                    'driver_alive': alive, 'sent': writer.sent,
                    'canaries_published': watch.canaries,
                    'p0_messages': len(watch.p0_times), 'imu_messages': watch.imu_messages,
                    'silent_seconds': silent, 'bad_values': watch.bad_values[:5],
                    'diagnostics': {key: watch.link.get(key) for key in (
                        'frames', 'crc_errors', 'length_errors', 'version_errors',
                        'field_errors', 'range_errors', 'reader_errors', 'callback_errors',
                        'resyncs', 'discarded_bytes', 'port_state')},
                    'log': str(run['log'])}
            ok = (alive and silent == 0 and not watch.bad_values
                  and watch.canaries >= 0.9 * writer.sent['canaries'])
            figures['kept_publishing'] = ok
            passed &= ok
            report[frame_format] = figures
    finally:
        spinning.set()
        for run in runs.values():
            driver = run['driver']
            if driver.poll() is None:
                driver.send_signal(signal.SIGINT)
                try:
                    driver.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    driver.kill()
            os.close(run['master'])
        node.destroy_node()
        rclpy.try_shutdown()
    if args.json:
        print(json.dumps({'duration_s': args.duration_s, 'rate_hz': args.rate_hz,
                          'seed': args.seed, 'passed': passed, 'formats': report}))
    else:
        for frame_format, figures in report.items():
            verdict = 'kept publishing' if figures['kept_publishing'] else 'FAILED'
            print(f'{frame_format}: {verdict}: {figures["sent"]} sent in {args.duration_s:g} s, '
                  f'{figures["canaries_published"]} canaries published, '
                  f'{figures["silent_seconds"]} silent seconds, driver alive '
                  f'{figures["driver_alive"]}, diagnostics {figures["diagnostics"]}')
    return 0 if passed else 1


if __name__ == '__main__':
    sys.exit(main())
