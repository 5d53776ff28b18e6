"""Long jobs over worker processes with a progress bar (dataset generation, relabelling,
featurising): one place for the pool's set-up and tear-down."""

from __future__ import annotations

import multiprocessing as mp
import sys
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from tqdm import tqdm


def imap_progress(fn: Callable[[Any], Any], jobs: Iterable, workers: int, desc: str,
                  initializer: Callable[..., None] | None = None,
                  disable: bool = False) -> Iterator:
    """``fn`` over ``jobs`` in ``workers`` spawned processes (each set up by ``initializer``),
    results as they finish; with one worker, in this process, in order. A tqdm bar on
    stderr counts them; the pool is closed and joined however the caller stops."""
    jobs = list(jobs)
    bar = tqdm(total=len(jobs), desc=desc, file=sys.stderr, smoothing=0.05, disable=disable)
    pool = mp.get_context("spawn").Pool(workers, initializer=initializer) \
        if workers > 1 else None
    try:
        for res in (pool.imap_unordered(fn, jobs) if pool is not None else map(fn, jobs)):
            yield res
            bar.update()
    finally:
        bar.close()
        if pool is not None:
            pool.close()
            pool.join()
