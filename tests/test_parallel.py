"""radsim.parallel: a worker's simulator cache, and frames from spawned workers in the order asked.

A stand-in simulator (its frames say which process made them) keeps these tests to the pool
itself: the byte equality of real frames from workers is in test_simulator.py.
"""
from __future__ import annotations

import multiprocessing
import os

import pytest

from radsim import parallel


class CountingSpec:
    """A picklable spec whose simulators say which process made each frame."""

    made = 0  # simulators made in this process

    def __init__(self, name: str):
        self.name = name

    def make(self):
        CountingSpec.made += 1
        return StandIn(self.name)


class StandIn:
    def __init__(self, name: str):
        self.name, self.spec = name, CountingSpec(name)

    def frame(self, j: int):
        if j < 0:
            raise IndexError(f"frame {j} out of range")
        return os.getpid(), self.name, j


@pytest.fixture(autouse=True)
def _empty_cache():
    parallel.clear_simulators()
    CountingSpec.made = 0
    yield
    parallel.clear_simulators()


def test_cached_simulator_keeps_the_most_recently_used():
    n = parallel._CACHE_SIZE
    specs = [CountingSpec(f"s{i}") for i in range(n + 1)]
    first = parallel.cached_simulator(specs[0], "s0")
    assert parallel.cached_simulator(specs[0], "s0") is first and CountingSpec.made == 1  # built once per key
    kept = [parallel.cached_simulator(specs[i], f"s{i}") for i in range(1, n)]  # the cache is full
    assert parallel.cached_simulator(specs[0], "s0") is first  # s0 is now the most recent: the next evicts s1
    parallel.cached_simulator(specs[n], f"s{n}")
    assert CountingSpec.made == n + 1
    assert parallel.cached_simulator(specs[0], "s0") is first and CountingSpec.made == n + 1
    assert all(parallel.cached_simulator(specs[i], f"s{i}") is kept[i - 1] for i in range(2, n))
    assert parallel.cached_simulator(specs[1], "s1") is not kept[0] and CountingSpec.made == n + 2  # rebuilt
    parallel.clear_simulators()
    assert parallel.cached_simulator(specs[0], "s0") is not first and CountingSpec.made == n + 3


def test_frames_come_from_the_workers_in_the_order_asked():
    """Tasks of consecutive indices within one block go to the workers; the caller only collects,
    so every frame is made in another process, and they come back in the asked order."""
    sim = StandIn("x")
    order = [5, 1, 2, 17, 18, 3, 40, 41, 42, 43]
    for workers in (1, 2):  # one worker on a machine with a core to spare too: told not to, the caller does not help
        got = list(parallel.frames_in_workers(sim, order, workers=workers, block=16, local_until_ready=False))
        assert [(name, j) for _, name, j in got] == [("x", j) for j in order]
        assert all(pid != os.getpid() for pid, _, _ in got)
        assert 1 <= len({pid for pid, _, _ in got}) <= workers
    assert CountingSpec.made == 0  # the workers made their simulators, not this process
    assert multiprocessing.active_children() == []  # the pool is shut down at the end


def test_the_caller_simulates_until_a_worker_is_ready():
    """With local_until_ready the first task runs here: a spawned worker takes far longer to start
    (an interpreter and an import, > 50 ms) than the caller takes to reach its first task."""
    sim = StandIn("y")
    order = list(range(0, 48))
    got = list(parallel.frames_in_workers(sim, order, workers=1, block=16, local_until_ready=True))
    assert [j for _, _, j in got] == order
    assert got[0][0] == os.getpid()
    # the default: the caller helps only where the machine has a core beyond the workers
    cores = os.cpu_count() or 1
    got = list(parallel.frames_in_workers(sim, [0, 1], workers=cores, block=16))
    assert all(pid != os.getpid() for pid, _, _ in got)
    got = list(parallel.frames_in_workers(sim, [0, 1], workers=1, block=16))
    assert (got[0][0] == os.getpid()) == (cores > 1)
    assert multiprocessing.active_children() == []


def test_an_error_in_a_worker_reaches_the_caller_and_the_pool_closes():
    with pytest.raises(IndexError, match="frame -1 out of range"):
        list(parallel.frames_in_workers(StandIn("z"), [0, -1], workers=1, block=16, local_until_ready=False))
    assert multiprocessing.active_children() == []


def test_lanes_deal_contiguous_runs_and_take_from_the_longest_at_the_end():
    """Lane k of m items over n lanes holds round(k m / n) .. round((k + 1) m / n) - 1, taken in
    order; an empty lane takes the last item of the longest other lane (the first on a tie)."""
    from radsim.engines import Lanes

    lanes = Lanes(range(10), 3)  # bounds 0, 3, 7, 10
    assert [lanes.take(0) for _ in range(3)] == [0, 1, 2]
    assert lanes.take(2) == 7
    assert lanes.take(0) == 6  # lane 0 is empty: lane 1 (3, 4, 5, 6) is the longest
    assert lanes.take(0) == 5  # lanes 1 (3, 4, 5) and 2 (8, 9) -> lane 1
    assert lanes.take(0) == 4  # a tie, lanes 1 (3, 4) and 2 (8, 9): the first
    assert lanes.take(0) == 9  # lane 2 (8, 9) is the longest now
    assert [lanes.take(1), lanes.take(1), lanes.take(2)] == [3, 8, None]
    assert Lanes([], 2).take(1) is None
