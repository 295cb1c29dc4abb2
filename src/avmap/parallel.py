"""Independent tasks on several cores (joblib processes), results in order."""
from __future__ import annotations

from joblib import Parallel, parallel_config


def ordered(tasks, jobs: int):
    """Results, in order, of joblib ``delayed`` tasks: in ``jobs`` processes, or here.

    Lazily: at most a few tasks beyond the running ones are dispatched at a time, so a
    generator of tasks holding large arrays is not materialised whole. Each worker runs its
    BLAS / OpenMP on one thread on any machine, so results equal those of one process on one
    thread (scikit-learn's threaded k-means sums its chunks in thread order).
    """
    if jobs > 1:
        with parallel_config(backend="loky", inner_max_num_threads=1):
            return Parallel(n_jobs=jobs, return_as="generator")(tasks)
    return (fn(*args, **kwargs) for fn, args, kwargs in tasks)
