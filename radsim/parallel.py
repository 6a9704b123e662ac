"""Worker processes: the one pool helper of radsim, and frames of one simulator from workers.

* :func:`spawn_pool`: the way radsim starts worker processes. They are spawned, not forked
  (Embree and BLAS keep threads that a fork would not carry), so each imports radsim afresh
  (about half a second).
* :func:`cached_simulator`: a worker's simulators, built once per process from a picklable
  :class:`~radsim.simulator.SimulatorSpec` and kept for the next task of the same sequence.
* :func:`frames_in_workers` (behind ``Simulator.frames(workers=N)``): each worker makes the
  caller's simulator from its spec (the scenario is sent over, so the scene is not built again);
  work goes in tasks of consecutive frames within one state block, so the block-wise state
  evaluation stays amortised, two tasks per worker in flight; the caller only collects. When the
  machine has a core to spare beyond the workers, the caller also simulates the first tasks itself
  until a worker is up (on 2 cores with 2 workers that only slows the workers' start). Frames are
  yielded in the order asked for. A frame depends only on (seed, sequence, index), so the result
  does not depend on the number of workers.

The dataset generator's engines (:mod:`radsim.engines`) run their work units on the same pool.
This module imports nothing of the simulator: specs arrive pickled and make their simulator.
"""
from __future__ import annotations

import itertools
import os
from collections import OrderedDict
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

_CACHE_SIZE = 4  # simulators kept per process: the sequences of its lane's first pass (radsim generate) and a few more
_SIMULATORS: OrderedDict = OrderedDict()  # key -> Simulator, most recently used last


def spawn_pool(workers: int, initializer=None, initargs=()) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes (a calling script needs the usual
    ``if __name__ == "__main__":`` guard)."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                               initializer=initializer, initargs=initargs)


def cached_simulator(spec, key):
    """The simulator ``spec.make()`` of this process for ``key`` (any hashable naming the spec:
    equal keys must mean equal specs), built on first use and kept for the next tasks."""
    sim = _SIMULATORS.get(key)
    if sim is None:
        sim = spec.make()
        _SIMULATORS[key] = sim
        while len(_SIMULATORS) > _CACHE_SIZE:
            _SIMULATORS.popitem(last=False)
    else:
        _SIMULATORS.move_to_end(key)
    return sim


def clear_simulators() -> None:
    """Drop this process's cached simulators (their scenes)."""
    _SIMULATORS.clear()


# ----------------------------------------------------------------------------------- frames
_FRAMES_KEY = "frames_in_workers"


def _init_frames_worker(spec) -> None:
    cached_simulator(spec, _FRAMES_KEY)


def _ready() -> bool:
    return True


def _simulate(indices: list[int]):
    return [_SIMULATORS[_FRAMES_KEY].frame(j) for j in indices]


def frames_in_workers(sim, indices: list[int], workers: int, block: int,
                      local_until_ready: bool | None = None):
    """Yield the frames ``indices`` of ``sim``, simulated by ``workers`` spawned processes that
    make it from ``sim.spec``, in runs of consecutive indices within one ``block``; this process
    simulates tasks itself until a worker is ready when ``local_until_ready`` (default: when the
    machine has more cores than ``workers``)."""
    if local_until_ready is None:
        local_until_ready = (os.cpu_count() or 1) > workers
    tasks = [list(run) for _, run in itertools.groupby(indices, key=lambda j: j // block)]
    pool = spawn_pool(workers, _init_frames_worker, (sim.spec,))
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
