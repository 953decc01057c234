"""A native call's points split among threads: the C functions of a robot's checker and
distance barrier evaluate each configuration on its own (its numbers depend on it alone), and
ctypes lets go of the interpreter while they run, so contiguous runs of a batch go to the
cores side by side, each with a scratch of its own (:func:`threads.native_threads` of them).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor


def split(B: int, scratches: Sequence[int], part: Callable[[int, int, int], None],
          at_least: int) -> None:
    """``part(lo, hi, scratch)`` over the B points: in as many contiguous runs as there are
    ``scratches`` (addresses) where B is at least ``at_least``, the first on this thread and
    the others on :func:`_pool`'s; else once."""
    threads = len(scratches) if B >= at_least else 1
    edges = [B * i // threads for i in range(threads + 1)]
    others = [_pool(threads - 1).submit(part, edges[i], edges[i + 1], scratches[i])
              for i in range(1, threads)]
    part(edges[0], edges[1], scratches[0])
    for other in others:
        other.result()


#: The pools by size, this process's: a child forked after a split has none of their threads
#: (its copy of a pool would queue work that nothing runs), so a fork forgets them.
_pools: dict[int, ThreadPoolExecutor] = {}
os.register_at_fork(after_in_child=_pools.clear)


def _pool(workers: int) -> ThreadPoolExecutor:
    """The threads that take a call's other runs, once a process per size."""
    pool = _pools.get(workers)
    if pool is None:
        pool = _pools[workers] = ThreadPoolExecutor(max(workers, 1),
                                                    thread_name_prefix="msketch-native")
    return pool
