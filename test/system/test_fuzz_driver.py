"""A short run of tools/fuzz_driver.py: random valid-CRC frames never stop the driver."""

import json
import os
from pathlib import Path
import subprocess
import sys

FUZZER = Path(__file__).resolve().parents[2] / 'tools' / 'fuzz_driver.py'


def test_a_short_fuzz_run_keeps_both_drivers_publishing(tmp_path):
    result = subprocess.run(
        [sys.executable, str(FUZZER), '--duration-s', '4', '--seed', '7', '--json',
         '--log-dir', str(tmp_path)],
        capture_output=True, text=True, timeout=180, env=dict(os.environ))
    report = json.loads(result.stdout)
    assert result.returncode == 0 and report['passed'], report
    for frame_format in ('binary', 'csv'):
        figures = report['formats'][frame_format]
        assert figures['driver_alive'] and figures['silent_seconds'] == 0
        assert figures['sent']['fuzzed'] > 200
        assert figures['canaries_published'] >= 0.9 * figures['sent']['canaries']
        diagnostics = figures['diagnostics']
        assert diagnostics['reader_errors'] == '0' and diagnostics['port_state'] == 'open'
    # The fuzzed frames were refused by the checks of issue 19, not by the CRC.
    assert int(report['formats']['csv']['diagnostics']['field_errors']) > 50
    assert int(report['formats']['binary']['diagnostics']['range_errors']) > 50
