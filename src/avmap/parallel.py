"""Independent tasks on several cores (joblib processes or threads), results in order."""
from __future__ import annotations

from joblib import Parallel, parallel_config
from threadpoolctl import threadpool_limits


def ordered(tasks, jobs: int, threads: bool = False):
    """Results, in order, of joblib ``delayed`` tasks: in ``jobs`` processes (or, with
    ``threads``, threads of this process), or here.

    Lazily: at most a few tasks beyond the running ones are dispatched at a time, so a
    generator of tasks holding large arrays is not materialised whole. Each worker runs its
    BLAS / OpenMP on one thread on any machine, so results equal those of one process on one
    thread (scikit-learn's threaded k-means sums its chunks in thread order). Threads suit
    tasks that spend their time in code that releases the GIL (the compiled kernels of
    :mod:`avmap.synthesis._em`, BLAS): nothing is pickled, neither the models sent nor the arrays
    returned.
    """
    if jobs <= 1:
        return (fn(*args, **kwargs) for fn, args, kwargs in tasks)
    if threads:
        return _threaded(tasks, jobs)
    with parallel_config(backend="loky", inner_max_num_threads=1):
        return Parallel(n_jobs=jobs, return_as="generator")(tasks)


def _threaded(tasks, jobs: int):
    """:func:`ordered` in ``jobs`` threads, BLAS on one thread meanwhile (a generator: the
    limit holds while its results are drawn)."""
    with threadpool_limits(limits=1):
        yield from Parallel(n_jobs=jobs, backend="threading", return_as="generator")(tasks)
