"""
CPU share of the serial_driver process at 50, 100 and 200 Hz frame rates.

    .venv/bin/python benchmarks/driver_cpu.py [--rates 50 100 200] [--seconds 10]

For each rate a virtual_stm32 board streams on a pseudo-terminal, a serial_driver
process reads it and publishes, and this process subscribes to ``pressure/p0`` (so the
driver publishes to a real subscriber) and counts what arrives. The driver's CPU time
(user + system, from psutil) over the measuring window, divided by the wall time, is
its share of one core. Goal: under 10 % of one core at 200 Hz. DDS discovery stays on
this host.
"""

import argparse
import os
import signal
import subprocess
import sys
import time
import uuid

import psutil
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import FluidPressure


def measure(rate_hz, seconds, warmup_s=2.0):
    """Return (driver CPU % of one core, messages received per second on pressure/p0)."""
    namespace = f'/bench{uuid.uuid4().hex[:8]}'
    board = subprocess.Popen(
        [sys.executable, '-m', 'lateral_line_estimator.commands.virtual_stm32', '--rate-hz',
         str(rate_hz), '--lead-in-s', '1'], stdout=subprocess.PIPE, text=True)
    port = board.stdout.readline().strip()
    driver = subprocess.Popen(
        [sys.executable, '-m', 'lateral_line_estimator.nodes.serial_driver', '--ros-args',
         '-r', f'__ns:={namespace}', '-p', f'port:={port}'])
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('driver_cpu_benchmark', namespace=namespace, context=context)
    received = []
    node.create_subscription(FluidPressure, 'pressure/p0', lambda m: received.append(1),
                             qos_profile_sensor_data)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        # Measure from warmup_s after the first message: start-up is not steady state.
        while not received:
            executor.spin_once(timeout_sec=0.05)
        deadline = time.monotonic() + warmup_s
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        process = psutil.Process(driver.pid)
        cpu_start, wall_start, count_start = process.cpu_times(), time.monotonic(), len(received)
        while time.monotonic() - wall_start < seconds:
            executor.spin_once(timeout_sec=0.05)
        cpu_end, wall = process.cpu_times(), time.monotonic() - wall_start
        used = (cpu_end.user - cpu_start.user) + (cpu_end.system - cpu_start.system)
        return 100 * used / wall, (len(received) - count_start) / wall
    finally:
        executor.remove_node(node)
        node.destroy_node()
        rclpy.shutdown(context=context)
        for process in (driver, board):
            process.send_signal(signal.SIGINT)
            process.wait(timeout=10)


def main():
    """Print the CPU table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[50, 100, 200])
    parser.add_argument('--seconds', type=float, default=10.0)
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', '61')
    print(f'{"rate Hz":>8} {"driver CPU % of one core":>25} {"p0 messages/s":>14}')
    for rate_hz in args.rates:
        cpu, received = measure(rate_hz, args.seconds)
        print(f'{rate_hz:8.0f} {cpu:25.1f} {received:14.1f}')


if __name__ == '__main__':
    main()
