"""``benchmarks/executor_cpu.py``: its ``no-update`` node, the estimator node minus its update."""

from support.scripts import load_script


def test_the_no_update_node_answers_every_frame_and_every_service():
    benchmark = load_script('benchmarks/executor_cpu.py')
    row = benchmark.measure('no-update', rate_hz=50.0, seconds=1.0)
    # No tare, no warm-up: the replaced update makes every frame's estimates valid at once,
    # as the robot's node publishes once it runs (the real one would still be taring).
    assert row['estimates'] >= 0.9 * row['frames'], row
    assert row['valid_estimates'] >= 0.9 * row['frames'], row
    assert row['tare_answered'] and row['parameters_answered'], row
    assert row['exit_code'] == 0 and 0.0 < row['cpu_percent'] < 100.0, row
