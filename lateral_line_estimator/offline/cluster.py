"""
A Dask cluster for the offline tools' parallel work (``--scheduler``).

``--scheduler ADDRESS`` names a running ``distributed`` scheduler (``tcp://HOST:PORT``,
started by ``dask scheduler`` with ``dask worker ADDRESS`` on each machine);
``local[:N]`` starts a ``LocalCluster`` of N single-threaded worker processes (default:
one per core) on this host, listening on 127.0.0.1 only (its status page, too, on a
free port).
:func:`connect` yields a :class:`Cluster`, whose :meth:`Cluster.joblib_backend` runs
joblib's parallel calls on it (``offline.parallel.workers``). dask and distributed are
the optional ``distributed`` extra: nothing imports them without ``--scheduler``.
"""

from contextlib import contextmanager
from dataclasses import dataclass
import logging
import os
import re

from joblib import parallel_config

#: Prefix of a scheduler text that asks for a LocalCluster on this host.
LOCAL = 'local'
#: The only address a LocalCluster listens on.
LOOPBACK = '127.0.0.1'


@dataclass(frozen=True)
class Scheduler:
    """
    Where the parallel work runs: a scheduler's ``address``, or a LocalCluster.

    ``address`` None means a LocalCluster of ``n_workers`` processes on this host.
    """

    address: str = None
    n_workers: int = 0

    def describe(self):
        """Return the scheduler in words, for logs and reports."""
        if self.address is None:
            return f'{LOCAL}:{self.n_workers}'
        return self.address


def parse_scheduler(text):
    """
    Return the :class:`Scheduler` of a ``--scheduler`` text.

    ``local`` (one worker per core), ``local:N`` (N >= 1 workers), or a scheduler
    address ``[PROTOCOL://]HOST:PORT``; anything else raises ``ValueError``.
    """
    if text == LOCAL or text.startswith(LOCAL + ':'):
        count = text[len(LOCAL) + 1:] or str(os.cpu_count() or 1)
        if not count.isdigit() or int(count) < 1:
            raise ValueError(f"scheduler {text!r}: expected 'local' or 'local:N' with N a "
                             'positive number of worker processes')
        return Scheduler(n_workers=int(count))
    if not re.fullmatch(r'([a-z]+://)?[^\s:/]+:\d+', text):
        raise ValueError(f'scheduler {text!r}: expected a scheduler address such as '
                         "tcp://10.0.0.5:8786, or 'local[:N]'")
    return Scheduler(address=text)


class Cluster:
    """A connected ``distributed.Client`` and what the offline tools need of it."""

    def __init__(self, client, scheduler):
        self.client = client
        self.scheduler = scheduler

    @property
    def n_threads(self):
        """Return the number of worker threads the scheduler knows now."""
        return sum(self.client.nthreads().values())

    def joblib_backend(self, shared=()):
        """
        Return the context in which joblib's parallel calls run on this cluster.

        ``shared`` arrays are copied to every worker on entry (``client.scatter``
        with broadcast), and a call passing one of them (the same object) gets the
        worker's copy: the data cross the network once, and a worker that dies
        loses none of them while another lives.
        """
        return parallel_config(backend='dask', client=self.client, n_jobs=-1,
                               scatter=list(shared) or None)


@contextmanager
def connect(scheduler):
    """
    Yield a :class:`Cluster` for ``scheduler`` (a :class:`Scheduler`), or None for None.

    A LocalCluster is started for the block and closed after it; a remote scheduler's
    client is closed after it. Raises ``ValueError`` when dask or distributed is not
    installed, or the scheduler cannot be reached.
    """
    if scheduler is None:
        yield None
        return
    try:
        import distributed
    except ImportError:
        raise ValueError(f'scheduler {scheduler.describe()}: Dask is not installed; '
                         "install the optional extra: pip install '.[distributed]'") from None
    if scheduler.address is None:
        with distributed.LocalCluster(n_workers=scheduler.n_workers, threads_per_worker=1,
                                      processes=True, host=LOOPBACK,
                                      dashboard_address=f'{LOOPBACK}:0',
                                      silence_logs=logging.ERROR) as local:
            with distributed.Client(local) as client:
                yield Cluster(client, scheduler)
        return
    try:
        client = distributed.Client(scheduler.address, timeout='20s')
    except OSError as error:
        raise ValueError(f'scheduler {scheduler.address}: {error}') from None
    with client:
        yield Cluster(client, scheduler)
