"""
offline.cluster and offline.parallel on a real LocalCluster on loopback.

The scheduler text, sockets on 127.0.0.1 only, shared arrays sent to every worker once,
and an analysis that loses nothing when a worker process is killed in the middle.
"""

import os
import signal
import threading
import time

from lateral_line_estimator.analysis import (AnalysisSettings, experiments_from_dataset,
                                             run_analysis, SweepSettings)
from lateral_line_estimator.offline.cluster import connect, parse_scheduler, Scheduler
from lateral_line_estimator.offline.datasets import read_dataset
from lateral_line_estimator.offline.parallel import workers
import numpy as np
import psutil
import pytest
from support.simulated_study import simulate_small_study

pytestmark = pytest.mark.distributed

SMALL = AnalysisSettings(sweep=SweepSettings(n_trees=10, n_splits=2, methods=('RF', 'REG')),
                         final_trees=20)


def test_scheduler_texts():
    assert parse_scheduler('local:3') == Scheduler(n_workers=3)
    assert parse_scheduler('local') == Scheduler(n_workers=os.cpu_count())
    assert parse_scheduler('tcp://10.0.0.5:8786') == Scheduler(address='tcp://10.0.0.5:8786')
    assert parse_scheduler('lab-pc:8786').describe() == 'lab-pc:8786'
    assert parse_scheduler('local:2').describe() == 'local:2'
    for text in ('local:0', 'local:two', 'localhost', 'tcp://lab-pc', ''):
        with pytest.raises(ValueError, match='scheduler'):
            parse_scheduler(text)


def _sockets(process):
    """Return the inet sockets of ``process`` and its descendants."""
    sockets = []
    for each in [process, *process.children(recursive=True)]:
        try:
            sockets += each.net_connections(kind='inet')
        except psutil.NoSuchProcess:
            continue
    return sockets


def test_local_cluster_stays_on_loopback_and_shares_arrays_once():
    def where(shared_array, k):
        return os.getpid(), id(shared_array), float(shared_array[k])

    array = np.arange(50_000.0)
    with connect(parse_scheduler('local:2')) as cluster:
        assert cluster.n_threads == 2
        with workers(cluster=cluster, shared=[array]) as pool:
            results = pool.run([(where, (array, k)) for k in range(40)])
            # Broadcast on entry: one copy on each worker, before any task needed it.
            held = cluster.client.who_has()
        sockets = _sockets(psutil.Process())
    assert [value for _, _, value in results] == list(array[:40])
    worker_pids = {pid for pid, _, _ in results}
    assert worker_pids and os.getpid() not in worker_pids
    # Every task on a worker saw that worker's one copy, not a copy of its own.
    for pid in worker_pids:
        assert len({ident for each, ident, _ in results if each == pid}) == 1
    arrays = [holders for key, holders in held.items() if key.startswith('ndarray')]
    assert len(arrays) == 1 and len(arrays[0]) == 2
    listening = [s.laddr for s in sockets if s.status == psutil.CONN_LISTEN]
    assert len(listening) >= 5  # scheduler, status page, two nannies, two workers
    assert all(address.ip == '127.0.0.1' for address in listening)
    assert all(s.raddr.ip.startswith('127.') for s in sockets if s.raddr)


@pytest.fixture(scope='module')
def experiments(tmp_path_factory):
    directory = simulate_small_study(tmp_path_factory.mktemp('study'))
    return [experiment for state in ('f', 'beta')
            for experiment in experiments_from_dataset(
                read_dataset(directory / f'{state}.csv'), f'{state}.csv')]


def test_a_worker_killed_mid_run_loses_nothing(experiments):
    expected = run_analysis(experiments, SMALL, n_jobs=1, progress=False).summary
    killed, finished = {}, threading.Event()
    with connect(parse_scheduler('local:2')) as cluster:
        client = cluster.client
        pids = client.run(os.getpid)

        def kill_a_busy_worker():
            deadline = time.monotonic() + 60
            while not finished.is_set() and time.monotonic() < deadline:
                busy = [address for address, keys in client.processing().items() if keys]
                if busy:
                    os.kill(pids[busy[0]], signal.SIGKILL)
                    killed['pid'] = pids[busy[0]]
                    return
                time.sleep(0.005)

        killer = threading.Thread(target=kill_a_busy_worker)
        killer.start()
        result = run_analysis(experiments, SMALL, progress=False, cluster=cluster)
        finished.set()
        killer.join()
        # The nanny replaced the killed process; its tasks ran again elsewhere.
        assert 'pid' in killed and killed['pid'] not in client.run(os.getpid).values()
    assert result.summary == expected
