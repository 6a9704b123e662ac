"""The PCAc-style learned accumulator (issue 16): heads, exact targets, training, checkpoints, methods."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from accumulate import accumulate_sequence, make_corrector, make_estimator, score_accumulation  # noqa: E402
from accumulate.ego.base import motion_from_twist as motion_from_twist_np  # noqa: E402
from radsim.geometry import se3_exp as se3_exp_np  # noqa: E402
from accumulate.pcac import geometry as G  # noqa: E402
from accumulate.pcac.config import PcacConfig  # noqa: E402
from accumulate.pcac.data import collate, window_inputs  # noqa: E402
from accumulate.pcac.dataset import PcacWindows  # noqa: E402
from accumulate.pcac.inference import (DEFAULT_CHECKPOINT, NO_DOPPLER_CHECKPOINT, CheckpointError,  # noqa: E402
                                       PcacRunner, load_checkpoint)
from accumulate.pcac.losses import pcac_loss  # noqa: E402
from accumulate.pcac.metrics import match_instances  # noqa: E402
from accumulate.pcac.model import EgoHead, PcacModel, doppler_velocity, sinkhorn  # noqa: E402
from accumulate.pcac.targets import DYNAMIC_CLASS, collate_targets  # noqa: E402
from accumulate.pcac.train import run_batch, train  # noqa: E402
from radsim.simulator import Simulator  # noqa: E402


@pytest.fixture(autouse=True)
def one_thread():
    """Tests share the CPU with each other (and other jobs): one torch thread, restored after."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def urban():
    """A short VoD-like urban drive with moving objects (default radar, timing and odometry)."""
    sim = Simulator("urban", seed=11, frames=12, lidar=False)
    return [sim.frame(i) for i in range(12)]


@pytest.fixture(scope="module")
def windows(urban):
    return PcacWindows.from_sequences([urban], scans=3)


def _batch(windows, idx, given=False):
    items = [windows[i] for i in idx]
    b = collate([x[0] for x in items], [given] * len(items))
    return b, collate_targets([x[1] for x in items], b["index"])


# ----------------------------------------------------------------------------- geometry and ego head
def test_se3_exp_and_twist_motion_match_numpy():
    rng = np.random.default_rng(0)
    for w, v, tau in [(rng.normal(size=3) * 0.3, rng.normal(size=3) * 5, 0.154), (np.zeros(3), [8.0, 0.1, 0], 0.077),
                      (np.array([0, 0, 1e-7]), [3.0, 0, 0], 0.1)]:
        T = G.se3_exp(torch.tensor(w * tau, dtype=torch.float64), torch.tensor(np.asarray(v) * tau, dtype=torch.float64))
        np.testing.assert_allclose(T.numpy(), se3_exp_np(np.r_[np.asarray(w) * tau, np.asarray(v) * tau]), atol=1e-12)
        M = G.motion_from_twist(torch.tensor(w)[None], torch.tensor(v, dtype=torch.float64)[None],
                                torch.tensor([tau], dtype=torch.float64))[0]
        np.testing.assert_allclose(M.numpy(), motion_from_twist_np(v, w, tau), atol=1e-12)


def test_se2_motion_and_planar_kabsch():
    p = torch.tensor([[1.0, 2.0], [3.0, -1.0], [0.5, 0.5]], dtype=torch.float64)
    c = torch.zeros(3, 2, dtype=torch.float64)
    v = torch.tensor([[2.0, -1.0]] * 3, dtype=torch.float64)
    tau = torch.full((3,), 0.5, dtype=torch.float64)
    np.testing.assert_allclose(G.se2_exp_apply(p, c, v, torch.zeros(3, dtype=torch.float64), tau).numpy(),
                               (p + v * 0.5).numpy(), atol=1e-15)  # no rotation: a translation by v tau
    q = G.se2_exp_apply(p, c, torch.zeros_like(v), torch.full((3,), 0.4, dtype=torch.float64), tau)
    np.testing.assert_allclose(q.norm(dim=1).numpy(), p.norm(dim=1).numpy(), atol=1e-12)  # rotation about c
    R = G.rot2(torch.tensor(0.3, dtype=torch.float64))
    dst = p @ R.T + torch.tensor([1.0, -2.0], dtype=torch.float64)
    theta, t = G.weighted_procrustes_2d(p, dst, torch.ones(3, dtype=torch.float64))
    assert abs(float(theta) - 0.3) < 1e-9 and np.allclose(t.numpy(), [1.0, -2.0], atol=1e-9)


def test_sinkhorn_finds_a_permutation_and_never_exceeds_unit_mass():
    perm = torch.tensor([2, 0, 3, 1])
    logits = torch.full((1, 4, 4), -20.0)
    logits[0, torch.arange(4), perm] = 0.0
    m = torch.ones(1, 4, dtype=torch.bool)
    P = sinkhorn(logits, m, m, torch.tensor(-5.0), 5)
    assert torch.equal(P[0].argmax(1), perm)
    assert float(P.sum(2).max()) <= 1 + 1e-6 and float(P.sum(1).max()) <= 1 + 1e-6
    assert float(P[0, torch.arange(4), perm].min()) > 0.99  # slack exp(-5) against exp(0): < 1 % leaks


def test_doppler_least_squares_is_exact_without_noise_and_ignores_movers():
    rng = np.random.default_rng(1)
    xyz = rng.uniform([2, -20, -1], [50, 20, 3], size=(200, 3))
    v_s = np.array([7.5, -0.4, 0.05])
    d = xyz / np.linalg.norm(xyz, axis=1, keepdims=True)
    v_r = -d @ v_s
    v_r[:40] += rng.uniform(2, 8, 40)  # 20 % moving targets, far off the static relation
    w = torch.ones(1, 200, dtype=torch.float64)
    v = doppler_velocity(torch.tensor(xyz)[None], torch.tensor(v_r)[None], w, iters=8, cauchy=0.2, ridge=0.0)
    # Cauchy weights of the movers fall to (0.2 / >= 2 m/s)^2 <= 1 % but not to zero: 40 movers keep
    # ~0.1 points' worth of weight at 2-8 m/s residuals, a few mm/s where the geometry is strong
    # (x, y) and ~10x more in z (elevations within +-3 m at 2-50 m: d_z is small, v_z poorly conditioned)
    assert np.all(np.abs(v[0].numpy() - v_s) < [5e-3, 5e-3, 5e-2])
    w[0, :40] = 0  # a perfect static probability: the plain least squares is exact
    v = doppler_velocity(torch.tensor(xyz)[None], torch.tensor(v_r)[None], w, iters=0, cauchy=0.2, ridge=0.0)
    np.testing.assert_allclose(v[0].numpy(), v_s, atol=1e-10)


def test_interval_fit_recovers_the_scan_gap():
    """Two scans of the same isolated reflectors 154 ms apart while the nominal gap is 0.1 s: the
    matching finds the displacement, so the fitted interval is the true one."""
    cfg = PcacConfig.preset("tiny")
    head = EgoHead(cfg).double()
    with torch.no_grad():
        head.desc_gain.zero_()
        head.slack.fill_(-8.0)
    g = np.stack(np.meshgrid(np.arange(5, 45, 4.0), np.arange(-16, 17, 4.0)), -1).reshape(-1, 2)
    p0 = torch.tensor(np.c_[g, np.zeros(len(g))])[None]
    v, w = torch.tensor([[9.0, 0.2, 0.0]], dtype=torch.float64), torch.tensor([[0.0, 0.0, 0.15]], dtype=torch.float64)
    tau_true = 2 / 13
    pk = G.transform(G.inv_rigid(G.motion_from_twist(w, v, torch.tensor([tau_true], dtype=torch.float64))), p0)
    ones, mask = torch.ones(1, len(g), dtype=torch.float64), torch.ones(1, len(g), dtype=torch.bool)
    desc = torch.zeros(1, len(g), cfg.desc_dim, dtype=torch.float64)
    tau = head.fit_interval(pk, p0, desc, desc, ones, ones, mask, mask, v, w, torch.tensor([0.1], dtype=torch.float64))
    # reflectors 4 m apart, kernel <= 1 m: a wrong partner weighs exp(-8) at most in the first pass
    # and nothing after; the Gauss-Newton steps converge to the exact interval
    assert abs(float(tau.detach()) - tau_true) < 1e-4


# ----------------------------------------------------------------------------- targets
def test_targets_are_the_exact_motion_and_score_zero_loss(urban, windows):
    """Every point moved by the exact ego and object motion (em-oracle + dyn-oracle, the
    project's exact pipeline) lands on its target; a prediction equal to it scores zero loss."""
    clouds = accumulate_sequence(urban, ego="em-oracle", dyn="dyn-oracle", scans=3)
    checked = 0
    for inputs, targets in windows:
        j = inputs.frames[0][1]
        c = clouds[j]
        assert [f[1] for f in inputs.frames] == c.frames
        ok = np.all(np.isfinite(targets.target), axis=1)
        assert ok.sum() > 0.7 * len(ok)  # only clutter (false alarms, ghosts) has no target
        assert np.all(np.isin(np.flatnonzero(~ok), np.flatnonzero(targets.cls == 2)))
        # the accumulator's order is the window's (newest first, rows in order)
        np.testing.assert_allclose(c.xyz[ok], targets.target[ok], atol=1e-9)
        checked += int(ok.sum())
    assert checked > 3000
    cfg = PcacConfig.preset("tiny")
    model = PcacModel(cfg)
    batch, tg = _batch(windows, [4, 7])
    out = model(batch, instances=tg["instance"])
    out["ego"]["T_ref_scan"] = tg["T_ref_scan"]
    out["motion"]["x_corr"] = tg["target"]
    terms = pcac_loss(cfg, batch, tg, out)["terms"]
    # float32 points 50 m out: rounding ~4e-6 m
    assert terms["ego"] < 2e-5 and terms["motion"] < 2e-5
    assert (tg["cls"] == DYNAMIC_CLASS).sum() > 20  # the window does hold moving objects


def test_heads_shapes_and_units(windows):
    cfg = PcacConfig.preset("tiny")
    torch.manual_seed(0)
    model = PcacModel(cfg)
    batch, tg = _batch(windows, [5, 6])
    B, S, N, _ = batch["points"].shape
    with torch.no_grad():
        out = model(batch, instances=tg["instance"])
    assert out["enc"]["static_logit"].shape == (B, S, N) and out["enc"]["desc"].shape == (B, S, N, cfg.desc_dim)
    np.testing.assert_allclose(out["enc"]["desc"].norm(dim=-1).numpy(), 1.0, atol=1e-5)  # unit descriptors
    T = out["ego"]["T_ref_scan"]
    assert T.shape == (B, S, 4, 4)
    R = T[..., :3, :3]
    np.testing.assert_allclose((R.transpose(-1, -2) @ R).numpy(), np.broadcast_to(np.eye(3), R.shape), atol=1e-5)
    assert torch.equal(T[:, 0], torch.eye(4).expand(B, 4, 4))  # the reference scan is the frame itself
    tau = out["ego"]["tau"]
    assert torch.all(tau[:, 0] == 0) and torch.all(tau[:, 1:] > 0.03) and torch.all(tau[:, 1:] < 0.5)  # seconds
    # m/s: even untrained, the robust Doppler fit is the radar's velocity (~5-10 m/s in urban)
    err = (out["ego"]["velocity"] - tg["velocity"]).norm(dim=-1)
    assert float(err.max()) < 0.5
    assert out["seg_logits"].shape == (B, S, N, 3) and out["offset"].shape == (B, S, N, 2)
    assert out["point_velocity"].shape == (B, S, N, 2)
    mot = out["motion"]
    assert mot["x_corr"].shape == (B, S, N, 3)
    K = len(mot["ids"])
    assert K == len(torch.unique(tg["instance"][tg["instance"] >= 0]))
    assert mot["velocity"].shape == (K, 2) and mot["omega"].shape == (K,)
    # the least-squares start is a ground velocity in m/s: road users here move at < 20 m/s
    assert float(mot["velocity_init"].norm(dim=-1).max()) < 20.0
    ref = torch.arange(S)[None, :, None].expand(B, S, N) == 0
    # tau = 0: the newest scan does not move (its twist is applied about the instance centre in
    # float32, so positions ~10 m away round at ~1e-6 m)
    np.testing.assert_allclose(mot["x_corr"][ref].numpy(), out["x_ref"][ref].numpy(), atol=1e-5)


def test_tiny_model_overfits_a_window(windows):
    """One 3-scan window (~900 points, 133 on moving objects), 60 steps. The encoder sees each
    point's Doppler residual against the scan's RANSAC velocity, which separates static points from
    movers: its static cross-entropy must fall from ln 2 ~ 0.69 (an untrained guess) to a third of
    it, and the whole loss (dominated at first by the per-point velocity, 7 m/s off at the start)
    by 40 %. The object motion starts from the Doppler least-squares velocity (~0.13 m off); being
    fitted, it loses 40 % of that."""
    cfg = PcacConfig.preset("tiny", lr=1e-2)
    torch.manual_seed(0)
    model = PcacModel(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    batch, tg = _batch(windows, [9])
    first = None
    for _ in range(60):
        res = run_batch(model, batch, tg)
        opt.zero_grad()
        res["loss"].backward()
        opt.step()
        first = first or res["terms"] | {"loss": float(res["loss"].detach())}
    last = run_batch(model, batch, tg)
    assert first["static"] > 0.6 and last["terms"]["static"] < 0.23
    assert float(last["loss"].detach()) < 0.6 * first["loss"]
    assert last["terms"]["motion"] < 0.6 * first["motion"]  # metres


# ----------------------------------------------------------------------------- training, checkpoints
def test_train_writes_resumes_and_refuses_another_run(windows, tmp_path):
    cfg = PcacConfig.preset("tiny", batch_size=4)
    small = PcacWindows(windows.samples[2:10])
    full = train(small, cfg, 2, tmp_path / "a", seed=3, progress=False, verbose=False)
    assert len(full["history"]) == 2 and (tmp_path / "a" / "history.json").is_file()
    ck = torch.load(tmp_path / "a" / "last.pt", weights_only=True)  # plain tensors and values only
    assert ck["epoch"] == 1 and ck["config"] == cfg.to_dict()
    with pytest.raises(FileExistsError, match="another run"):
        train(small, cfg, 2, tmp_path / "a", seed=3, progress=False, verbose=False)
    # interrupted after the first epoch (2 steps), then resumed: the same weights as the full run
    train(small, cfg, 2, tmp_path / "b", seed=3, progress=False, verbose=False, max_steps=2)
    res = train(small, cfg, 2, tmp_path / "b", seed=3, resume=True, progress=False, verbose=False)
    assert [h["epoch"] for h in res["history"]] == [0, 1]
    cb = torch.load(tmp_path / "b" / "last.pt", weights_only=True)
    for k, v in ck["model"].items():
        torch.testing.assert_close(cb["model"][k], v, rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="different seed"):
        train(small, cfg, 2, tmp_path / "b", seed=4, resume=True, progress=False, verbose=False)


@pytest.mark.parametrize("path", [DEFAULT_CHECKPOINT, NO_DOPPLER_CHECKPOINT])
def test_shipped_checkpoints_load_weights_only(path):
    assert path.stat().st_size <= 5 * 2 ** 20
    ck = torch.load(path, map_location="cpu", weights_only=True)
    assert {"format", "model", "config", "meta"} <= set(ck)
    cfg = PcacConfig.from_dict(ck["config"])
    assert cfg.doppler == (path == DEFAULT_CHECKPOINT)
    assert ck["meta"]["command"].startswith("python benchmarks/train_pcac.py")
    assert set(ck["meta"]["data_seeds"].values()).isdisjoint({0, 1})  # paper_tables' seeds stay unseen
    model, meta = load_checkpoint(path)
    assert not model.training and meta == ck["meta"]


def test_bad_or_missing_checkpoint_is_one_line(tmp_path):
    missing = tmp_path / "nope.pt"
    with pytest.raises(CheckpointError) as e:
        make_estimator("em-pcac", checkpoint=missing)
    assert str(missing) in str(e.value) and "\n" not in str(e.value)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint at all")
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    wrong = tmp_path / "wrong.pt"
    ck = torch.load(DEFAULT_CHECKPOINT, weights_only=True)
    torch.save({**ck, "config": PcacConfig.preset("tiny").to_dict()}, wrong)
    for path, words in ((junk, "not a loadable"), (foreign, "not a radsim PCAc"), (wrong, "do not fit")):
        with pytest.raises(ValueError) as e:
            make_corrector("dyn-pcac", checkpoint=path)
        assert str(path) in str(e.value) and words in str(e.value) and "\n" not in str(e.value)


def test_train_accumulator_cli_errors_are_one_line(tmp_path, capsys):
    from radsim.cli import main

    assert main(["train-accumulator", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and f"--data {tmp_path / 'none'}: no such folder" in err
    # a checkpoint given as a method option on the command line: the same one line, exit 2
    missing = tmp_path / "nope.pt"
    assert main(["score-ego", "--scenario", "straight", "--frames", "3", "--no-lidar", "--methods",
                 f"em-pcac?checkpoint={missing}", "--out", str(tmp_path / "scores")]) == 2
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and str(missing) in err


def test_importing_accumulate_does_not_import_torch():
    code = ("import sys, accumulate, accumulate.ego, accumulate.dynamic, accumulate.evaluation, accumulate.registry, accumulate.pcac; "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


# ----------------------------------------------------------------------------- methods
def test_em_pcac_and_dyn_pcac_run_through_score_accumulation(urban):
    rows = score_accumulation([urban], egos=["em-pcac", "no-correction"], dyns=["none", "dyn-pcac"], scans=3)
    by = {(r["ego"], r["dyn"]): r for r in rows}
    assert len(rows) == 4 and all(r["frames"] == len(urban) for r in rows)
    # the car drives ~0.6-1 m per frame: without ego-motion static points are off by ~1 m; any
    # working estimator is far below (em-p, with the 13/10 Hz timing error, is at ~0.15 m)
    assert by[("em-pcac", "none")]["static_err_median_m"] < 0.3 * by[("no-correction", "none")]["static_err_median_m"]
    # objects move 0.5-1.5 m per frame here; the correction must remove most of it
    assert by[("em-pcac", "dyn-pcac")]["dynamic_err_median_m"] < 0.5 * by[("em-pcac", "none")]["dynamic_err_median_m"]
    assert by[("em-pcac", "dyn-pcac")]["tail_fraction"] < by[("em-pcac", "none")]["tail_fraction"]


def test_dyn_pcac_given_and_model_compensation_agree_on_static_points(urban):
    for compensate in ("given", "model"):
        clouds = accumulate_sequence(urban[:6], ego="em-p", dyn="dyn-pcac", scans=3, compensate=compensate)
        base = accumulate_sequence(urban[:6], ego="em-p", dyn="none", scans=3)
        moved = np.linalg.norm(clouds[-1].xyz - base[-1].xyz, axis=1) > 0
        cur = clouds[-1].age == 0
        assert not moved[cur].any()  # the newest scan is never moved
        assert moved.sum() < 0.5 * len(moved)  # only the points it took for moving objects


def test_runner_on_a_single_real_vod_scan(vod_example):
    from radsim.datasets.vod import VodDataset

    ds = VodDataset(vod_example, lidar=False)
    runner = PcacRunner()
    res = runner.run(window_inputs([ds[0].observation]))
    n = len(ds[0].observation.radar)
    assert res.probs.shape == (n, 3) and np.allclose(res.probs.sum(1), 1, atol=1e-5)
    np.testing.assert_allclose(res.x_corr, res.x_ref)  # one scan: nothing to move


def test_instance_matching():
    true = np.array([0, 0, 0, 1, 1, -1, 2, 2])
    pred = np.array([5, 5, -1, 7, 7, 7, -1, -1])
    # instance 5 covers 2 of object 0's 3 points (IoU 2/3), 7 covers object 1 plus one more (2/3)
    assert match_instances(pred, true) == (2, 2, 3)
    assert match_instances(pred, true, min_iou=0.7) == (0, 2, 3)
