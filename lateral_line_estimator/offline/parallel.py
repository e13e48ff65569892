"""
Independent tasks through joblib: local worker processes, or a Dask cluster.

The offline tools' parallel work (the analysis's fits, training's candidates and folds,
the size study's forests) is lists of independent calls. :func:`workers` chooses where
they run: ``n_jobs`` local processes (joblib's default backend), or, given a
:class:`~lateral_line_estimator.offline.cluster.Cluster`, its Dask workers, to which the
``shared`` arrays are sent once for all the calls. Results come back in the order of
the calls whatever finished first, and every call runs its own inner joblib work
(scikit-learn's) sequentially, so no result depends on where or how widely it ran.
"""

from contextlib import contextmanager
import warnings

from joblib import delayed, Parallel, parallel_config
from tqdm import tqdm


class _Call:
    """A picklable call of ``function`` with ``ignored`` warning categories silenced."""

    def __init__(self, function, ignored):
        self.function = function
        self.ignored = ignored

    def __call__(self, *args):
        with warnings.catch_warnings():
            for category in self.ignored:
                warnings.simplefilter('ignore', category)
            # The task is the unit of parallelism: nested joblib work (forests, CV)
            # stays in this worker instead of going back to the cluster.
            with parallel_config(backend='sequential'):
                return self.function(*args)


class Workers:
    """Runs lists of ``(function, args)`` calls on the workers :func:`workers` chose."""

    def __init__(self, n_jobs):
        self.n_jobs = n_jobs

    def run(self, calls, progress=False, description='', unit='fit', ignored=()):
        """
        Run ``calls`` (``(function, args)`` pairs); return their results in call order.

        ``progress`` draws a tqdm bar on standard error that advances as results come
        in; ``ignored`` lists warning categories the calls do not report. Arrays among
        ``args`` that :func:`workers` shared travel as references to the shared copy.
        """
        calls = list(calls)
        # return_as='generator' (ordered) is what joblib 1.3 (Ubuntu 24.04) and later
        # both accept; 'generator_unordered' came with 1.4.
        outputs = Parallel(n_jobs=self.n_jobs, return_as='generator')(
            delayed(_Call(function, tuple(ignored)))(*args) for function, args in calls)
        return list(tqdm(outputs, total=len(calls), desc=description, unit=unit,
                         disable=None if progress else True))


@contextmanager
def workers(n_jobs=1, cluster=None, shared=()):
    """
    Yield the :class:`Workers` of ``n_jobs`` local processes, or of ``cluster``.

    ``n_jobs`` is joblib's (-1: all cores) and is ignored with a ``cluster`` (a
    ``cluster.Cluster``), whose every worker thread takes tasks; ``shared`` are the
    arrays many calls pass (their identity counts): with a cluster they are copied to
    every worker once, on entry.
    """
    if cluster is None:
        yield Workers(n_jobs)
        return
    with cluster.joblib_backend(shared):
        yield Workers(-1)
