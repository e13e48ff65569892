"""
The estimator node's CPU under each rclpy executor, fed whole frames at a fixed rate.

    .venv/bin/python benchmarks/executor_cpu.py [--rate-hz 50] [--seconds 20]
    .venv/bin/python benchmarks/executor_cpu.py --executors single events

Per executor a child process builds the estimator node (shipped bundle, params.yaml's
values, ``input_topics: frame``) and spins it with that executor: ``direct``
(the package's ``nodes.executor.DirectExecutor``, what the nodes run on), ``single``
(``SingleThreadedExecutor``, what ``rclpy.spin`` uses), ``multi``
(``MultiThreadedExecutor``, 2 threads) or ``events`` (``rclpy.experimental.EventsExecutor``,
the C++ events executor). ``no-update`` is ``direct`` with the estimator's update
replaced by one that returns valid estimates at once: the same node, subscription,
decoding, services and publications, so its figure is what the ROS layer costs per
frame, and its difference to ``direct`` is the update's share. This process publishes
the simulated flume's frames (nominal state, after the tare's still water) as
``lateral_line/frame`` messages at ``--rate-hz``, measures once the node's tare and
feature windows are past, subscribes to ``relative_pose`` and
``relative_estimates`` (so the node builds and sends both, as for a formation
controller) and, once the estimates flow, calls the node's ``tare`` service and reads
a parameter (``get_parameters``): an executor that serves neither cannot run the node.
Figures: the child's user + system CPU (psutil) over the window, % of one core; the
estimates received, and how many of them had every state valid (``relative_estimates``
flags 0); whether the service calls were answered.
"""

import argparse
import os
import subprocess
import sys
import time

import psutil

#: Seconds of frames before measuring, at least (discovery, bundle load); longer when the
#: bundle's tare and feature windows need it.
WARMUP_S = 4.0
EXECUTORS = ('direct', 'single', 'multi', 'events', 'no-update')


def _skip_updates(node):
    """Make the node's estimator answer every frame with valid estimates, computing nothing."""
    from lateral_line_estimator.estimation.estimator import Estimate, EstimateSet
    from lateral_line_estimator.layout import STATE_SPECS

    estimates = {state: Estimate(STATE_SPECS[state].nominal, 0.01)
                 for state in node.estimator.states}
    node.estimator.update = lambda frame: EstimateSet(frame.stamp_ns, estimates)


def child(kind):
    """Build the estimator node and spin it with the executor ``kind`` (in the child)."""
    from lateral_line_estimator.nodes.estimator_node import EstimatorNode
    from lateral_line_estimator.nodes.executor import DirectExecutor
    from lateral_line_estimator.paths import default_params_file
    import rclpy
    from rclpy.executors import (ExternalShutdownException, MultiThreadedExecutor,
                                 SingleThreadedExecutor)

    rclpy.init(args=['--ros-args', '--params-file', str(default_params_file()),
                     '-r', '__ns:=/executor_bench'])
    node = EstimatorNode()
    if kind == 'no-update':
        _skip_updates(node)
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor()
    elif kind == 'multi':
        executor = MultiThreadedExecutor(num_threads=2)
    elif kind in ('direct', 'no-update'):
        executor = DirectExecutor()
    else:
        executor = SingleThreadedExecutor()
    executor.add_node(node)
    print('spinning', flush=True)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def measure(kind, rate_hz, seconds):
    """Run one executor's child, feed it, return its figures."""
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from lateral_line_estimator.estimation.bundle import load_bundle
    from lateral_line_estimator.frame_record import FRAME_TOPIC
    from lateral_line_estimator.nodes.estimate_messages import decode_relative_estimates
    from lateral_line_estimator.nodes.frame_message import FrameMessage
    from lateral_line_estimator.nodes.service_call import call
    from lateral_line_estimator.offline.estimator_bench import simulated_stream, warmup_frames
    from lateral_line_estimator.paths import default_models_dir
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from rcl_interfaces.srv import GetParameters
    from sensor_msgs.msg import PointCloud2
    from std_srvs.srv import Trigger

    # The simulated flume at its nominal state after the tare's still water: measuring
    # starts once the node's tare and feature windows are past, so it estimates every state.
    bundle = load_bundle(default_models_dir())
    warmup_s = max(WARMUP_S, warmup_frames(bundle) / bundle.pretreatment.rate_hz + 1.0)
    frames, _ = simulated_stream(bundle, warmup_s + seconds + 1.0, rate_hz=rate_hz)
    process = subprocess.Popen([sys.executable, __file__, '--child', kind],
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('executor_bench_feeder', namespace='/executor_bench',
                             context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    received, valid = [], []
    node.create_subscription(PoseWithCovarianceStamped, 'relative_pose',
                             lambda message: received.append(time.monotonic()), 100)
    # What a formation controller reads: without a subscriber the node would not build it.
    node.create_subscription(
        PointCloud2, 'relative_estimates',
        lambda message: valid.append(all(
            flags == 0 for _, _, flags in decode_relative_estimates(message).values())), 100)
    publisher = node.create_publisher(PointCloud2, FRAME_TOPIC, qos_profile_sensor_data)
    frame = FrameMessage('lateral_line/array')
    try:
        assert process.stdout.readline().strip() == 'spinning', 'the child did not start'
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        child_process = psutil.Process(process.pid)
        period_s, start = 1.0 / rate_hz, time.monotonic()
        cpu_before = window_start = None
        index = 0
        while time.monotonic() - start < warmup_s + seconds:
            sample = frames[min(index, len(frames) - 1)]
            publisher.publish(frame.fill(
                node.get_clock().now().to_msg(), sample.pressure_pa.tolist(), [True] * 9,
                sample.accel_mps2.tolist(), sample.gyro_radps.tolist(), True))
            index += 1
            if cpu_before is None and time.monotonic() - start >= warmup_s:
                cpu_before, window_start = sum(child_process.cpu_times()[:2]), time.monotonic()
                received_before, valid_before = len(received), len(valid)
            wake = start + index * period_s
            while time.monotonic() < wake:
                executor.spin_once(timeout_sec=max(0.0, wake - time.monotonic()))
        elapsed = time.monotonic() - window_start
        cpu = 100.0 * (sum(child_process.cpu_times()[:2]) - cpu_before) / elapsed
        estimates = len(received) - received_before
        valid_estimates = sum(valid[valid_before:])
        answered = []
        for srv_type, name, request in (
                (Trigger, 'tare', Trigger.Request()),
                (GetParameters, 'estimator/get_parameters',
                 GetParameters.Request(names=['input_topics']))):
            client = node.create_client(srv_type, name)
            answered.append(call(executor, client, request, timeout_s=10.0) is not None)
    finally:
        process.send_signal(2)
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    return {'executor': kind, 'cpu_percent': cpu, 'frames': int(seconds * rate_hz),
            'estimates': estimates, 'valid_estimates': valid_estimates,
            'tare_answered': answered[0],
            'parameters_answered': answered[1], 'exit_code': process.returncode}


def main(argv=None):
    """Run the benchmark (or, with --child, the node); return 0."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--rate-hz', type=float, default=50.0, help='frame rate, Hz')
    parser.add_argument('--seconds', type=float, default=20.0, help='measuring window, s')
    parser.add_argument('--executors', nargs='+', choices=EXECUTORS, default=list(EXECUTORS))
    parser.add_argument('--child', choices=EXECUTORS, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.child:
        child(args.child)
        return 0
    print(f'{psutil.cpu_count()} CPUs; load average {os.getloadavg()[0]:.2f}; '
          f'{args.rate_hz:g} Hz for {args.seconds:g} s per executor', flush=True)
    print(f"{'executor':>10}{'CPU %':>8}{'frames':>8}{'estimates':>11}{'valid':>7}{'tare':>6}"
          f"{'params':>8}{'exit':>6}")
    for kind in args.executors:
        row = measure(kind, args.rate_hz, args.seconds)
        print(f"{row['executor']:>10}{row['cpu_percent']:8.1f}{row['frames']:8d}"
              f"{row['estimates']:11d}{row['valid_estimates']:7d}"
              f"{'yes' if row['tare_answered'] else 'NO':>6}"
              f"{'yes' if row['parameters_answered'] else 'NO':>8}{row['exit_code']:6d}",
              flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
