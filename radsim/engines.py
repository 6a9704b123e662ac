"""Engines that run independent work units: in this process, in local worker processes, or on Ray.

::

    with make_engine("local", workers=2) as engine:          # or make_engine("ray", address="auto")
        for item, result, where in engine.map(fn, items):      # as the units finish, in any order
            ...

``fn(item)`` is a module-level function (pickled by reference, so every worker, on any machine,
must have radsim installed) that does one unit of work and returns something small. It must be
idempotent: Ray runs a unit again when the worker running it dies (and ``radsim generate``'s units
write their files atomically and skip what is already written, so a second run of a unit gives the
same bytes). ``where`` names the process or Ray node that ran the unit.

* ``local``: ``workers=1`` runs the units here, one after the other; with more, this process is
  one of the workers and ``workers - 1`` are spawned (:func:`radsim.parallel.spawn_pool`), each
  with one unit at a time, the units dealt out in contiguous lanes (:class:`Lanes`), so that
  neighbouring units run in the same process. A worker that dies ends the run with an error;
  rerunning resumes.
* ``ray``: one Ray task per unit, at most ``window`` in flight (default two per CPU of the cluster),
  spread over the nodes, retried up to ``max_retries`` times when its worker process dies or it
  raises ``OSError`` (a network file system's hiccup); other errors are not retried (they would
  fail again). ``address="local"`` starts a fresh Ray instance on this machine with ``workers``
  CPUs and shuts it down at the end; ``"auto"``, ``"HOST:PORT"`` or ``"ray://HOST:PORT"`` join a
  running cluster (``ray start --head``; see ``docs/scale-out.md``); an already initialised Ray
  (``ray.init`` in the caller) is used as it is. Ray is an optional dependency, imported only here.
"""
from __future__ import annotations

import os
import queue
import socket
import threading
from collections import deque
from concurrent.futures import FIRST_COMPLETED, wait

from .errors import RadsimError
from .parallel import spawn_pool

ENGINES = ("local", "ray")
RAY_REQUIREMENT = "ray==2.58.0"  # the tested version, as pinned by the `ray` extra in pyproject.toml
RAY_INSTALL_HINT = f"pip install 'radsim[ray]' (or pip install '{RAY_REQUIREMENT}')"
LOCAL_OBJECT_STORE_BYTES = 200 * 1024 ** 2  # a fresh local instance: units pass specs of a few MB


class EngineError(RadsimError, RuntimeError):
    """An engine cannot run (Ray missing, cluster unreachable, a worker process died): the user can
    act on it (install Ray, check the address, rerun to resume), so the command line prints it as
    one line."""


def make_engine(name: str = "local", workers: int = 1, address: str | None = None, **options):
    """The engine ``name`` (``"local"`` or ``"ray"``); ``address`` only applies to Ray."""
    if name == "local":
        if address is not None:
            raise ValueError("--address only applies to --engine ray")
        return LocalEngine(workers)
    if name == "ray":
        return RayEngine(address=address or "local", workers=workers, **options)
    raise ValueError(f"unknown engine {name!r}; choose from {', '.join(ENGINES)}")


def _where() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


class LocalEngine:
    """Units in this process (``workers=1``), or in this process and ``workers - 1`` spawned ones.

    With ``workers > 1`` the units are dealt out in **lanes**: contiguous runs of the items, one
    per process, this process (the caller) being one of the workers. Each process works through
    its own lane in order; one whose lane is empty takes the last unit of the longest other lane.
    Neighbouring units (``radsim generate``'s chunks of one sequence, the sequences a process
    described in the first pass) so stay in one process, which keeps their simulator and last
    scans, and only the units taken at the end move. Each spawned process is its own one-process
    pool with one unit at a time (a feeder thread keeps them busy), so a unit runs where its lane
    says. The caller's imports and the scenes it built are not wasted, one process fewer has to
    start, and no unit waits in a queue behind another at the end.
    """

    name = "local"

    def __init__(self, workers: int = 1):
        if int(workers) != workers or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        self.workers = int(workers)
        self._pools = []  # one single-process pool per spawned worker, from start() to close()

    def start(self) -> None:
        """Spawn the other worker processes now (they import radsim meanwhile, ~0.5 s) rather
        than on the first :meth:`map`."""
        if self.workers > 1 and not self._pools:
            self._pools = [spawn_pool(1) for _ in range(self.workers - 1)]
            for pool in self._pools:  # a pool spawns its process on the first task
                pool.submit(_import_simulator)

    @property
    def slots(self) -> int:
        """Units that run at the same time."""
        return self.workers

    def versions(self) -> dict:
        return {}

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        for pool in self._pools:
            pool.shutdown(wait=True, cancel_futures=True)
        self._pools = []

    def map(self, fn, items, window: int | None = None):
        """Yield ``(item, fn(item), where)`` for every item, as the units finish (``window`` is
        not used: each spawned process has one unit at a time)."""
        items = list(items)
        if self.workers == 1 or len(items) <= 1:
            for item in items:
                yield item, fn(item), _where()
            return
        self.start()
        lanes = Lanes(items, self.workers)
        stop, finished = threading.Event(), queue.SimpleQueue()

        def feed():  # keeps every spawned process busy with its lane; reports each finished unit
            pending = {}  # future -> (lane, item)
            try:
                while True:
                    busy = {lane for lane, _ in pending.values()}
                    for lane, pool in enumerate(self._pools, start=1):
                        item = None if lane in busy or stop.is_set() else lanes.take(lane)
                        if item is not None:
                            pending[pool.submit(_call_here, fn, item)] = (lane, item)
                    if not pending:
                        return
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for future in done:
                        finished.put((pending.pop(future)[1], future))
            except BaseException as e:  # the pool is broken or shut down: the caller raises it
                finished.put((None, e))
            finally:
                finished.put(None)

        feeder = threading.Thread(target=feed, name="radsim-feeder", daemon=True)
        feeder.start()
        feeding = True
        try:
            while True:
                while True:  # report everything the other workers have finished so far
                    try:
                        got = finished.get_nowait()
                    except queue.Empty:
                        break
                    if got is None:
                        feeding = False
                    else:
                        yield _result(*got)
                item = None if stop.is_set() else lanes.take(0)
                if item is not None:  # this process's own lane
                    yield item, fn(item), _where()
                    continue
                if not feeding:
                    return
                got = finished.get()  # nothing left to take: wait for the others' last units
                if got is None:
                    feeding = False
                else:
                    yield _result(*got)
        except BaseException:
            stop.set()
            self.close()  # Ctrl-C or an error: cancel what has not started, let running units finish
            raise
        finally:
            stop.set()
            feeder.join()


class Lanes:
    """Items dealt into ``n`` contiguous lanes of near-equal length (lane ``k`` holds items
    ``round(k m / n) .. round((k + 1) m / n) - 1``). :meth:`take` gives a lane's next item in
    order, or, once it is empty, the last item of the longest other lane (the first such lane on
    a tie), or None when every lane is empty. Thread-safe."""

    def __init__(self, items, n: int):
        items = list(items)
        bounds = [round(k * len(items) / n) for k in range(n + 1)]
        self._lanes = [deque(items[a:b]) for a, b in zip(bounds, bounds[1:])]
        self._lock = threading.Lock()

    def take(self, lane: int):
        with self._lock:
            own = self._lanes[lane]
            if own:
                return own.popleft()
            longest = max(self._lanes, key=len)
            return longest.pop() if longest else None


def _result(item, future):
    from concurrent.futures.process import BrokenProcessPool

    """``(item, result, where)`` of a finished future; ``item`` None: ``future`` is the feeder's error."""
    try:
        if item is None:
            raise future
        result, where = future.result()
    except BrokenProcessPool:
        raise EngineError("a worker process died (killed, or out of memory); "
                          "run the same command again to resume") from None
    return item, result, where


def _take(iterator, n: int) -> list:
    """Up to ``n`` next items of ``iterator``."""
    out = []
    for _ in range(max(0, n)):
        try:
            out.append(next(iterator))
        except StopIteration:
            break
    return out


def _import_simulator() -> None:
    """A spawned worker's first task: import the simulator (numpy, scipy, Embree; ~0.5 s) while
    the caller is busy, rather than on its first unit."""
    import radsim.simulator  # noqa: F401


def _call_here(fn, item):
    return fn(item), _where()


def _call_on_ray(fn, item):
    import ray

    return fn(item), ray.get_runtime_context().get_node_id()


class RayEngine:
    """One Ray task per unit (see the module docstring)."""

    name = "ray"

    def __init__(self, address: str = "local", workers: int | None = None, max_retries: int = 3,
                 window: int | None = None, object_store_bytes: int = LOCAL_OBJECT_STORE_BYTES):
        if workers is not None and (int(workers) != workers or workers < 1):
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        if not isinstance(address, str) or not address:
            raise ValueError(f"--address must be 'local', 'auto', HOST:PORT or ray://HOST:PORT, got {address!r}")
        if int(max_retries) != max_retries or max_retries < 0:
            raise ValueError(f"max_retries must be an integer >= 0, got {max_retries!r}")
        if window is not None and (int(window) != window or window < 1):
            raise ValueError(f"window must be a positive integer, got {window!r}")
        self.address, self.workers, self.max_retries = address, workers, int(max_retries)
        self.window = window  # tasks in flight (default: two per CPU of the cluster)
        self.object_store_bytes = int(object_store_bytes)
        self._ray = None
        self._started = False  # True when this engine started (and so shuts down) Ray

    # --- connection -------------------------------------------------------------------------
    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def connect(self):
        if self._ray is not None:
            return self._ray
        try:
            import ray
        except ImportError:
            raise EngineError(f"--engine ray needs Ray, which is not installed: {RAY_INSTALL_HINT}") from None
        if not ray.is_initialized():
            kwargs = dict(address=self.address, include_dashboard=False, log_to_driver=False,
                          logging_level="warning")
            if self.address == "local":  # a fresh instance: ours to size
                os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
                kwargs.update(num_cpus=self.workers or os.cpu_count() or 1,
                              object_store_memory=self.object_store_bytes)
            elif self.address.startswith("ray://"):
                kwargs = dict(address=self.address, logging_level="warning")  # Ray Client takes no more
            try:
                ray.init(**kwargs)
            except (ConnectionError, RuntimeError, ValueError) as e:
                raise EngineError(f"--address {self.address}: cannot start or reach Ray ({e})") from None
            self._started = True
        self._ray = ray
        return ray

    def start(self) -> None:
        self.connect()

    def close(self) -> None:
        if self._started and self._ray is not None:
            self._ray.shutdown()
        self._ray, self._started = None, False

    @property
    def slots(self) -> int:
        ray = self.connect()
        return max(1, int(ray.cluster_resources().get("CPU", 1)))

    def versions(self) -> dict:
        return {"ray": self.connect().__version__}

    # --- work -------------------------------------------------------------------------------
    def map(self, fn, items, window: int | None = None):
        """Yield ``(item, fn(item), node id)`` for every item, as the tasks finish."""
        ray = self.connect()
        remote = ray.remote(_call_on_ray).options(max_retries=self.max_retries, retry_exceptions=[OSError],
                                                  scheduling_strategy="SPREAD")
        window = max(1, window or self.window or 2 * self.slots)
        todo, pending = iter(list(items)), {}
        try:
            while True:
                for item in _take(todo, window - len(pending)):
                    pending[remote.remote(fn, item)] = item
                if not pending:
                    return
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    item = pending.pop(ref)
                    try:
                        result, where = ray.get(ref)
                    except ray.exceptions.RayTaskError as e:  # the unit's own error, e.g. a ValueError
                        cause = getattr(e, "cause", None)
                        raise (cause if isinstance(cause, Exception) else e.as_instanceof_cause()) from None
                    except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as e:
                        raise EngineError(f"a Ray task failed after {self.max_retries} retries ({type(e).__name__}); "
                                          "run the same command again to resume") from None
                    yield item, result, where
        finally:
            for ref in pending:  # stopped early (Ctrl-C, an error): kill the units still running
                ray.cancel(ref, force=True)
            if pending:  # and wait until they are gone, so that nothing writes behind the caller's back
                ray.wait(list(pending), num_returns=len(pending), timeout=30)
