"""The Ray engine of ``radsim generate``: the same bytes as the local engine, a task whose worker
dies is retried without changing a byte, an interrupted run resumes without rewriting finished
frames, and a two-node cluster shares the units. A missing Ray is one clear line."""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from radsim.cli import main as cli_main
from radsim.datasets import generate as gen
from radsim.engines import EngineError, LocalEngine, RayEngine

RADAR = dict(scenario="urban", sequences=2, frames=6, seed=4, gap=2, lidar=False, progress=False)


def tree_bytes(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def file_stats(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_ino, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ray") / "ref"
    gen.generate(out, **RADAR)  # local engine, one process, whole sequences
    return tree_bytes(out)


def test_ray_writes_the_bytes_of_the_local_engine(ray_local, reference, tmp_path):
    """Local with 1 and 2 workers and Ray (one task per unit of 2 frames) write the same tree."""
    local2 = tmp_path / "local2"
    gen.generate(local2, workers=2, chunk=2, **RADAR)
    assert tree_bytes(local2) == reference
    units = []
    out = tmp_path / "ray"
    gen.generate(out, engine="ray", chunk=2, on_unit=lambda r, where: units.append((r.sequence, r.start, where)), **RADAR)
    assert tree_bytes(out) == reference
    assert sorted(u[:2] for u in units) == [(s, a) for s in (0, 1) for a in (0, 2, 4)]
    assert {u[2] for u in units} == {ray_local.get_runtime_context().get_node_id()}  # one node here


def _dies_once(unit):
    """A unit whose worker process dies on its first attempt, after writing one frame and leaving a
    half-written temporary file (as a kill in the middle of a write would)."""
    marker = Path(unit.out).parent / f"died-{unit.sequence}-{unit.start}"
    if unit.sequence == 1 and unit.start == 2 and not marker.exists():
        marker.touch()
        gen.write_unit(dataclasses.replace(unit, stop=unit.start + 1))
        Path(unit.out, "radar/training/velodyne", f".{gen.frame_id(unit.first_frame + 3)}.bin.dead.tmp").write_bytes(b"x")
        os._exit(1)  # no clean-up at all: the worker is gone
    return gen.write_unit(unit)


class _DiesOnce(RayEngine):
    def map(self, fn, items, window=None):
        return super().map(_dies_once if fn is gen.write_unit else fn, items, window)


def test_a_task_whose_worker_dies_is_retried_and_the_bytes_are_unchanged(ray_local, reference, tmp_path):
    ray_local.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import tests/
    out, results = tmp_path / "ds", []
    gen.generate(out, engine=_DiesOnce(max_retries=2), chunk=2, on_unit=lambda r, where: results.append(r), **RADAR)
    assert (tmp_path / "died-1-2").exists()  # the first attempt did die
    assert tree_bytes(out) == reference  # the stale temporary file is gone too
    retried = [r for r in results if (r.sequence, r.start) == (1, 2)]
    assert [r.written for r in retried] == [1]  # the retry wrote only the frame the dead attempt had not


def test_an_interrupted_ray_run_resumes_without_rewriting_finished_frames(ray_local, reference, tmp_path):
    out, seen = tmp_path / "ds", []

    def interrupt(result, where):  # Ctrl-C on the driver once the first unit is in
        seen.append(result)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        gen.generate(out, engine="ray", chunk=2, on_unit=interrupt, **RADAR)
    assert not list(out.rglob(".*.tmp"))  # the killed units' temporary files are gone
    before = file_stats(out)
    finished = [k for k in before if "radar_5frames/training" in k]
    assert 0 < len(finished) < 12  # some frames finished, not all
    gen.generate(out, engine="ray", chunk=2, **RADAR)
    assert tree_bytes(out) == reference
    after = file_stats(out)
    for stack in finished:  # every file of a finished frame is untouched
        fid = Path(stack).stem
        for k, v in before.items():
            if fid in k:
                assert after[k] == v, k


_CLUSTER_DRIVER = """
import json, sys
import ray
from radsim.datasets.generate import generate
where = {}
generate(sys.argv[2], engine="ray", address=sys.argv[1], chunk=2, progress=False,
         on_unit=lambda r, node: where.setdefault(node, []).append([r.sequence, r.start]), **json.loads(sys.argv[3]))
print(json.dumps(where))
"""


def test_a_two_node_cluster_shares_the_units(ray_local, reference, tmp_path):
    """Two Ray nodes (one CPU each) joined as a cluster; the driver, another process, connects by
    address: both nodes write frames, and the tree is the same."""
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, connect=False,
                      head_node_args={"num_cpus": 1, "include_dashboard": False, "object_store_memory": 80 * 1024 ** 2})
    try:
        node = cluster.add_node(num_cpus=1, object_store_memory=80 * 1024 ** 2)
        cluster.wait_for_nodes()
        out = tmp_path / "ds"
        env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
        proc = subprocess.run([sys.executable, "-c", _CLUSTER_DRIVER, cluster.address, str(out),
                               json.dumps({k: v for k, v in RADAR.items() if k != "progress"})],
                              capture_output=True, text=True, env=env, timeout=240)
        assert proc.returncode == 0, proc.stderr[-2000:]
        where = json.loads(proc.stdout.strip().splitlines()[-1])
        assert set(where) == {cluster.head_node.node_id, node.node_id}  # both nodes wrote units
        assert sorted(u for units in where.values() for u in units) == [[s, a] for s in (0, 1) for a in (0, 2, 4)]
        assert tree_bytes(out) == reference
    finally:
        cluster.shutdown()


def test_a_units_own_error_reaches_the_command_line_as_one_line(ray_local, tmp_path, capsys):
    """A bad simulator option fails in the first Ray task; the driver reports that error, not a
    remote traceback."""
    rc = cli_main(["generate", "--out", str(tmp_path / "ds"), "--engine", "ray", "--frames", "2", "--no-lidar",
                   "--option", "radar=nope", "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("radsim generate: ") and "nope" in err[0], err


def test_a_missing_ray_is_one_line_saying_how_to_install_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if not installed: import ray raises ImportError
    with pytest.raises(EngineError, match=r"needs Ray, which is not installed: pip install 'radsim\[ray\]'"):
        RayEngine().connect()
    out = tmp_path / "ds"
    assert cli_main(["generate", "--out", str(out), "--engine", "ray", "--frames", "2", "--no-lidar",
                     "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("radsim generate: --engine ray needs Ray") and "pip install" in err[0]
    assert not out.exists()  # refused before anything was written


def test_engine_options_are_checked():
    with pytest.raises(ValueError, match="--address only applies to --engine ray"):
        gen.generate("x", address="auto", progress=False)
    with pytest.raises(ValueError, match="workers must be a positive integer"):
        LocalEngine(0)
