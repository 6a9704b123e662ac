"""Frames of one simulator from worker processes (``Simulator.frames(workers=N)``).

``N`` worker processes are spawned (not forked: Embree and BLAS keep threads that a fork would
not carry); each builds its own :class:`~radsim.simulator.Simulator` from the caller's scenario
(sent over, so the scene is not built again) and arguments: about half a second. Work goes in
tasks of consecutive frames within one state block, so the block-wise state evaluation stays
amortised, two tasks per worker in flight; the caller only collects. When the machine has a core
to spare beyond the workers, the caller also simulates the first tasks itself until a worker is
up (on 2 cores with 2 workers that only slows the workers' start). Frames are yielded in the order asked for. A frame depends only on (seed,
sequence, index), so the result does not depend on the number of workers.
"""
from __future__ import annotations

import itertools
import os
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

_SIM = None  # a worker's simulator


def _init_worker(spec) -> None:
    global _SIM
    from .simulator import Simulator

    scenario, kwargs = spec
    _SIM = Simulator(scenario, **kwargs)


def _ready() -> bool:
    return True


def _simulate(indices: list[int]):
    return [_SIM.frame(j) for j in indices]


def frames_in_workers(sim, spec, indices: list[int], workers: int, block: int,
                      local_until_ready: bool | None = None):
    """Yield the frames ``indices`` of ``sim`` (made from ``spec`` = ``(scenario, kwargs)``),
    simulated by ``workers`` spawned processes, in runs of consecutive indices within one
    ``block``; this process simulates tasks itself until a worker is ready when
    ``local_until_ready`` (default: when the machine has more cores than ``workers``)."""
    if local_until_ready is None:
        local_until_ready = (os.cpu_count() or 1) > workers
    tasks = [list(run) for _, run in itertools.groupby(indices, key=lambda j: j // block)]
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                               initializer=_init_worker, initargs=(spec,))
    try:
        ready = pool.submit(_ready) if local_until_ready else None  # done once a worker has built its simulator
        pending = {}  # task number -> future
        for k, task in enumerate(tasks):
            if ready is None or ready.done():
                for m in range(k, min(len(tasks), k + 2 * workers)):
                    if m not in pending:
                        pending[m] = pool.submit(_simulate, tasks[m])
            future = pending.pop(k, None)
            yield from (future.result() if future is not None else [sim.frame(j) for j in task])
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
