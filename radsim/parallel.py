"""Frames of one simulator from worker processes (``Simulator.frames(workers=N)``).

``N`` worker processes are spawned (not forked: Embree and BLAS keep threads that a fork would
not carry); each builds its own :class:`~radsim.simulator.Simulator` from the arguments of the
caller's. Work goes in tasks of consecutive frames within one state block, so the block-wise state
evaluation stays amortised. Until the workers are up (about half a second) the caller simulates
the tasks itself; from then on every task goes to the workers, two per worker in flight, and the
caller only collects. Frames are yielded in the order asked for. A frame depends only on (seed,
sequence, index), so the result does not depend on the number of workers.
"""
from __future__ import annotations

import itertools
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


def frames_in_workers(sim, spec, indices: list[int], workers: int, block: int, local_until_ready: bool = True):
    """Yield the frames ``indices`` of ``sim`` (made from ``spec`` = ``(scenario, kwargs)``),
    simulated by ``workers`` spawned processes (and by this one until they are ready, unless
    ``local_until_ready`` is False), in runs of consecutive indices within one ``block``."""
    tasks = [list(run) for _, run in itertools.groupby(indices, key=lambda j: j // block)]
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                               initializer=_init_worker, initargs=(spec,))
    try:
        ready = pool.submit(_ready)  # done once a worker has built its simulator
        pending = {}  # task number -> future
        for k, task in enumerate(tasks):
            if ready.done() or not local_until_ready:
                for m in range(k, min(len(tasks), k + 2 * workers)):
                    if m not in pending:
                        pending[m] = pool.submit(_simulate, tasks[m])
            future = pending.pop(k, None)
            yield from (future.result() if future is not None else [sim.frame(j) for j in task])
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
