"""Agreement of ``radsim evaluate-detections --protocol vod`` with the official VoD devkit.

Builds prediction files from label files deterministically (boxes jittered in position, size and
heading, some dropped, some duplicated, some given the wrong class, false positives added, scores
that fall with the jitter; 2D boxes projected with P2 so the 40 px rule acts), evaluates them with
our implementation (``load_pairs`` + ``evaluate``, what the CLI runs) and, when a Python with the
devkit is given (a scratch venv with ``vod-tudelft`` and ``numba``; never a project dependency),
with ``vod.evaluation.Evaluation(label_dir).evaluate(pred_dir, current_class=[0, 1, 2])`` in a
subprocess, and writes both tables side by side.

Usage:
  python benchmarks/devkit_agreement.py --set "generated=/tmp/gen" --set "vod_example=../shared/vod_example" \
      [--variants 5] [--devkit-python /tmp/devkit/bin/python] [--work /tmp/devkit_agreement] \
      [--out benchmarks/results/devkit_agreement.md] [--offset-ablation]

Each ``--set NAME=ROOT`` is a VoD-layout root (labels in ``ROOT/lidar/training/label_2``, P2 from
``ROOT/lidar/training/calib`` or ``ROOT/radar/training/calib``). ``--variants`` perturbation seeds
per set; the first is tabulated in full, all enter the max |difference|. Without the devkit the
devkit columns are skipped with a message.

``--make-test-data`` instead writes the fixed inputs of ``tests/test_detection_devkit.py`` and the
devkit's numbers on them, with their provenance (devkit and numba versions, the command, SHA-256 of
every input file), to ``tests/data/devkit_agreement/``:

  python benchmarks/devkit_agreement.py --make-test-data --devkit-python /work/venvs/devkit/bin/python

Scratch venv: ``python3 -m venv /tmp/devkit && /tmp/devkit/bin/pip install --no-deps vod-tudelft
&& /tmp/devkit/bin/pip install numpy numba``. ``import vod`` also imports its visualisation
(matplotlib, k3d), which the evaluation never calls: the runner stubs those two modules if they
are missing rather than installing them.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from accumulate.detection.evaluate import CLASSES, DT_HEADING_OFFSET, evaluate
from accumulate.detection.iou import camera_iou
from accumulate.detection.io import frame_ids, load_pairs
from radsim.datasets.vod_files import KittiLabels, kitti_box_corners, project_boxes, read_calib, read_labels, write_labels
from radsim.sensors.rig import SensorRig

EVAL_CLASSES = list(CLASSES)
OUR_AREA = {"entire_area": "entire", "roi": "corridor"}

# Runs inside the devkit's Python. argv: JSON list of [label_dir, pred_dir]; prints JSON results.
DEVKIT_RUNNER = r'''
import json, sys, types, importlib.util
missing = {r for r in ("k3d", "matplotlib") if importlib.util.find_spec(r) is None}
for name in ("k3d", "matplotlib", "matplotlib.pyplot", "matplotlib.lines"):
    if name.split(".")[0] in missing:
        m = types.ModuleType(name)
        m.__getattr__ = lambda attr: None
        sys.modules[name] = m
import numpy as np
from vod.evaluation import Evaluation
from vod.evaluation import kitti_official_evaluate as ko, evaluation_common as kitti
from vod import get_frame_list_from_folder
import contextlib, io
out = []
for label_dir, pred_dir in json.loads(sys.argv[1]):
    with contextlib.redirect_stdout(io.StringIO()):
        res = Evaluation(test_annotation_file=label_dir).evaluate(result_path=pred_dir, current_class=[0, 1, 2])
        # R40 as well: the same do_eval the official function calls (it only returns R11)
        ids = get_frame_list_from_folder(pred_dir)
        dt = kitti.get_label_annotations(pred_dir, ids)
        gt = kitti.get_label_annotations(label_dir, ids)
        o5 = np.array([[0.7, 0.5, 0.5], [0.5, 0.25, 0.25], [0.5, 0.25, 0.25]])
        mo = np.stack([o5, o5], 0)
        r40 = {}
        for method, area in ((0, "entire_area"), (3, "roi")):
            r = ko.do_eval(gt, dt, [0, 1, 2], mo, False, custom_method=method)
            r40[area] = {"bev": r[5][:, 0, 1].tolist(), "3d": r[6][:, 0, 1].tolist()}
        # the devkit's own BEV / 3D overlaps (dt x gt per frame), to explain any difference
        ov = {}
        for metric, mname in ((1, "bev"), (2, "3d")):
            per_frame, *_ = ko.calculate_iou_partly(dt, gt, metric, 50)
            for fid, o in zip(ids, per_frame):
                ov[f"{mname}_{fid}"] = o
        np.savez(pred_dir.rstrip("/") + "_devkit_overlaps.npz", **ov)
    out.append({"r11": {a: {k: float(v) for k, v in d.items()} for a, d in res.items()}, "r40": r40,
                "frames": len(ids)})
print(json.dumps(out))
'''


def _p2(root: Path, fid: str) -> np.ndarray:
    for sub in ("lidar", "radar"):
        p = root / sub / "training" / "calib" / f"{fid}.txt"
        if p.is_file():
            return read_calib(p)[1]
    raise FileNotFoundError(f"no calib for {fid} under {root}")


def perturb(gt: KittiLabels, P2: np.ndarray, rng: np.random.Generator) -> KittiLabels:
    """Deterministic pseudo-detections from one frame's labels (camera-frame fields)."""
    keep = np.isin(gt.cls, EVAL_CLASSES + ["Van", "bicycle"])  # a few non-evaluated classes too
    names, loc, dims, ry, score = [], [], [], [], []
    for i in np.flatnonzero(keep):
        if rng.random() < 0.15:  # missed
            continue
        d_xz = rng.normal(0, 0.3, 2)
        d_y = rng.normal(0, 0.15)
        d_dim = np.exp(rng.normal(0, 0.12, 3))
        d_ry = rng.normal(0, 0.15)
        err = np.hypot(*d_xz) / 0.3 + abs(d_ry) / 0.15 + np.abs(np.log(d_dim)).sum() / 0.12
        name = str(gt.cls[i])
        if name in ("Pedestrian", "Cyclist") and rng.random() < 0.07:  # class confusion
            name = "Cyclist" if name == "Pedestrian" else "Pedestrian"
        names.append(name)
        loc.append(gt.location[i] + np.array([d_xz[0], d_y, d_xz[1]]))
        dims.append(gt.dims[i] * d_dim)
        ry.append(gt.rotation_y[i] + d_ry)
        score.append(np.clip(1.0 - 0.08 * err + rng.normal(0, 0.1), 0.02, 0.99))
        if rng.random() < 0.1:  # duplicate with a lower score
            names.append(name)
            loc.append(loc[-1] + np.array([rng.normal(0, 0.4), 0.0, rng.normal(0, 0.4)]))
            dims.append(dims[-1].copy())
            ry.append(ry[-1] + rng.normal(0, 0.3))
            score.append(score[-1] * rng.uniform(0.3, 0.9))
    n_fp = rng.poisson(2.0)
    if len(gt):
        for _ in range(n_fp):  # false positives: a label box moved a few metres, any class
            j = rng.integers(len(gt))
            names.append(str(rng.choice(EVAL_CLASSES)))
            loc.append(gt.location[j] + np.array([rng.uniform(-6, 6), rng.normal(0, 0.2), rng.uniform(-8, 8)]))
            dims.append(gt.dims[j] * np.exp(rng.normal(0, 0.2, 3)))
            ry.append(rng.uniform(-np.pi, np.pi))
            score.append(rng.uniform(0.02, 0.8))
    k = len(names)
    if k == 0:
        return KittiLabels.empty()
    out = KittiLabels(np.array(names), np.zeros(k, np.int64), np.zeros(k, np.int64), np.zeros(k),
                      np.zeros((k, 4)), np.array(dims), np.array(loc), np.array(ry), np.round(np.array(score), 4))
    out.bbox = project_boxes(kitti_box_corners(out), P2)
    out.alpha = out.rotation_y - np.arctan2(out.location[:, 0], out.location[:, 2])
    return out


def make_predictions(root: Path, pred_dir: Path, seed: int) -> int:
    label_dir = root / "lidar" / "training" / "label_2"
    pred_dir.mkdir(parents=True, exist_ok=True)
    ids = frame_ids(label_dir)
    for n, fid in enumerate(ids):
        rng = np.random.default_rng([seed, int(fid)])
        write_labels(pred_dir / f"{fid}.txt", perturb(read_labels(label_dir / f"{fid}.txt"), _p2(root, fid), rng))
    return len(ids)


def ours(label_dir: Path, pred_dir: Path, **kw) -> dict:
    gt, dt, _ = load_pairs(label_dir, pred_dir, "skip")
    res = evaluate(gt, dt, "vod", areas=("entire", "corridor"), **kw)
    return {a: {m: {c: (res["areas"][a][m][c]["ap11"], res["areas"][a][m][c]["ap40"], res["areas"][a][m][c]["num_gt"])
                    for c in CLASSES} for m in ("3d", "bev")} for a in ("entire", "corridor")}


def overlap_check(label_dir: Path, pred_dir: Path, thresholds=(0.25, 0.5)) -> dict:
    """Our IoU (float64) against the devkit's (float32, saved by the runner) for every pair:
    the largest difference and the pairs on opposite sides of a threshold."""
    z = np.load(str(pred_dir) + "_devkit_overlaps.npz")
    gt, dt, info = load_pairs(label_dir, pred_dir, "skip")
    worst, flips = 0.0, []
    for fid, g, d in zip(info["frames"], gt, dt):
        for m in ("bev", "3d"):
            o = camera_iou(d.location, d.dims, d.rotation_y + DT_HEADING_OFFSET, g.location, g.dims, g.rotation_y, m)
            k = z[f"{m}_{fid}"]
            if o.size == 0:
                continue
            worst = max(worst, float(np.abs(o - k).max()))
            for t in thresholds:
                for a, b in zip(*np.nonzero((o > t) != (k > t))):
                    flips.append(f"frame {fid} {m.upper()}: {d.name[a]} detection {a} / {g.name[b]} GT {b}, "
                                 f"IoU ours {o[a, b]:.6f}, devkit {k[a, b]:.6f}, threshold {t}")
    return {"max_iou_diff": worst, "flips": flips}


def run_devkit(python: str, pairs: list[tuple[Path, Path]]) -> list[dict]:
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as f:
        f.write(DEVKIT_RUNNER)
    arg = json.dumps([[str(a), str(b)] for a, b in pairs])
    r = subprocess.run([python, f.name, arg], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"devkit run failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def devkit_value(dk: dict, area: str, metric: str, cls: str, points: str) -> float:
    devkit_area = {"entire": "entire_area", "corridor": "roi"}[area]
    if points == "r11":
        return dk["r11"][devkit_area][f"{cls}_{metric}_all"]
    return dk["r40"][devkit_area][metric][CLASSES.index(cls)]


TEST_DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "devkit_agreement"
MARGIN = 1e-3  # no detection / GT pair of the test inputs has an IoU this close to a threshold

# Runs inside the devkit's Python: the versions the numbers were made with.
VERSIONS_RUNNER = r"""
import importlib.metadata as md, json, sys
print(json.dumps({"python": sys.version.split()[0],
                  **{p: md.version(p) for p in ("vod-tudelft", "numba", "numpy")}}))
"""


def _threshold_margin(label_dir: Path, pred_dir: Path) -> float:
    """Smallest |IoU - threshold| over every pair with IoU > 0 (ours, with the devkit's 0.01 rad)."""
    gt, dt, _ = load_pairs(label_dir, pred_dir, "skip")
    margin = np.inf
    for g, d in zip(gt, dt):
        for m in ("bev", "3d"):
            o = camera_iou(d.location, d.dims, d.rotation_y + DT_HEADING_OFFSET, g.location, g.dims, g.rotation_y, m)
            o = o[o > 0]
            for t in (0.25, 0.5):
                if o.size:
                    margin = min(margin, float(np.abs(o - t).min()))
    return margin


def make_test_inputs(out: Path) -> dict:
    """The fixed inputs of tests/test_detection_devkit.py, under ``out``:

    - ``perturbed/{label_2,pred}``: 24 frames of ``accumulate.detection.synthetic`` (seed 0, 9 objects
      within 48 m, so that far ones fall under the 40 px rule), every 6th Car renamed ``Van`` and
      every 5th Pedestrian ``Person_sitting`` (the KITTI neighbour classes, ignored GT), occlusion
      0 / 1 / 2 in turn; predictions by :func:`perturb`, with the first perturbation seed that
      leaves every pair at least ``MARGIN`` from an IoU threshold (so that the devkit's float32 IoU
      decides every pair as ours does).
    - ``straddle/{label_2,pred}``: 41 frames, one 4 x 2 m car each at z = 20 m and its detection moved
      1.325 m along it: IoU 0.5023 as it is, 0.4992 once turned by the devkit's 0.01 rad.
    """
    from accumulate.detection.synthetic import write_dataset

    if out.exists():
        shutil.rmtree(out)
    rig = SensorRig()
    with tempfile.TemporaryDirectory() as tmp:
        root = write_dataset(Path(tmp), n_frames=24, seed=0, n_objects=9, max_range=48.0)
        labels = out / "perturbed" / "label_2"
        n_car = n_ped = n_obj = 0
        for f in sorted((root / "lidar" / "training" / "label_2").glob("*.txt")):
            k = read_labels(f)
            for i, c in enumerate(k.cls):
                if c == "Car":
                    n_car += 1
                    k.cls[i] = "Van" if n_car % 6 == 0 else c
                elif c == "Pedestrian":
                    n_ped += 1
                    k.cls[i] = "Person_sitting" if n_ped % 5 == 0 else c
                k.occluded[i] = n_obj % 3
                n_obj += 1
            k.cls = k.cls.astype("<U16")
            write_labels(labels / f.name, k)
    for seed in range(100):
        pred = out / "perturbed" / "pred"
        if pred.exists():
            shutil.rmtree(pred)
        pred.mkdir(parents=True)
        for f in sorted(labels.glob("*.txt")):
            rng = np.random.default_rng([seed, int(f.stem)])
            write_labels(pred / f.name, perturb(read_labels(f), rig.P2, rng))
        margin = _threshold_margin(labels, pred)
        if margin >= MARGIN:
            break
    else:
        raise RuntimeError("no perturbation seed keeps every pair clear of the IoU thresholds")
    for frame in range(41):
        for sub, x in (("label_2", 0.0), ("pred", 1.325)):
            k = KittiLabels(np.array(["Car"]), np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros(1),
                            np.array([[100.0, 100.0, 200.0, 200.0]]), np.array([[1.5, 2.0, 4.0]]),
                            np.array([[x, 1.5, 20.0]]), np.zeros(1), np.ones(1))
            write_labels(out / "straddle" / sub / f"{frame:05d}.txt", k)
    return {"perturbation_seed": seed, "threshold_margin": margin}


def file_digests(folder: Path) -> dict[str, str]:
    """SHA-256 of every file under ``folder`` (relative paths, sorted)."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*.txt"))}


def record_devkit_numbers(devkit_python: str, out: Path, inputs: dict) -> dict:
    """Run the devkit on the test inputs (copies: the runner writes beside the prediction folder)
    and write ``out/devkit_numbers.json`` with the numbers and their provenance."""
    sets = ("perturbed", "straddle")
    with tempfile.TemporaryDirectory() as tmp:
        pairs = []
        for name in sets:
            shutil.copytree(out / name, Path(tmp) / name)
            pairs.append((Path(tmp) / name / "label_2", Path(tmp) / name / "pred"))
        numbers = run_devkit(devkit_python, pairs)
    versions = json.loads(subprocess.run([devkit_python, "-c", VERSIONS_RUNNER], capture_output=True, text=True,
                                         check=True).stdout)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=TEST_DATA.parents[2], capture_output=True,
                            text=True).stdout.strip()
    record = {
        "provenance": {
            "devkit": f"vod-tudelft {versions['vod-tudelft']} (numba {versions['numba']}, numpy {versions['numpy']}, "
                      f"Python {versions['python']})",
            "devkit_call": "vod.evaluation.Evaluation(label_2).evaluate(pred, current_class=[0, 1, 2]) for R11; "
                           "kitti_official_evaluate.do_eval(gt, dt, [0, 1, 2], overlaps, False, custom_method=0 | 3) "
                           "for R40 (benchmarks/devkit_agreement.py, DEVKIT_RUNNER)",
            "command": "python benchmarks/devkit_agreement.py --make-test-data --devkit-python " + devkit_python,
            "inputs_made_by": f"benchmarks/devkit_agreement.py make_test_inputs at radsim commit {commit}",
            **inputs,
            "sha256": {name: file_digests(out / name) for name in sets},
        },
        "sets": {name: {"r11": n["r11"], "r40": n["r40"], "frames": n["frames"]} for name, n in zip(sets, numbers)},
    }
    (out / "devkit_numbers.json").write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    return record


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", action="append", help="NAME=ROOT")
    ap.add_argument("--make-test-data", action="store_true",
                    help=f"write the fixed inputs and the devkit's numbers to {TEST_DATA} (needs --devkit-python)")
    ap.add_argument("--variants", type=int, default=5)
    ap.add_argument("--devkit-python", default="/tmp/devkit/bin/python")
    ap.add_argument("--work", default=str(Path(tempfile.gettempdir()) / "devkit_agreement"))
    ap.add_argument("--out", default="benchmarks/results/devkit_agreement.md")
    ap.add_argument("--offset-ablation", action="store_true",
                    help="also evaluate ours with dt_heading_offset=0 (without the devkit's +0.01 rad)")
    args = ap.parse_args(argv)
    have_devkit = Path(args.devkit_python).is_file()
    if args.make_test_data:
        if not have_devkit:
            ap.error(f"--make-test-data: devkit Python {args.devkit_python} not found (see the module docstring)")
        record = record_devkit_numbers(args.devkit_python, TEST_DATA, make_test_inputs(TEST_DATA))
        print(json.dumps(record["provenance"] | {"sha256": "..."}, indent=1))
        return 0
    if not args.set:
        ap.error("--set NAME=ROOT is required (or --make-test-data)")
    if not have_devkit:
        print(f"devkit Python {args.devkit_python} not found: devkit columns skipped "
              "(see the module docstring for the scratch venv)")
    work = Path(args.work)
    runs = []  # (set, variant, label_dir, pred_dir, frames)
    for spec in args.set:
        name, _, root = spec.partition("=")
        root = Path(root).resolve()
        for v in range(args.variants):
            pred = work / name / f"variant{v}"
            n = make_predictions(root, pred, v)
            runs.append((name, v, root / "lidar" / "training" / "label_2", pred, n))
    our = [ours(r[2], r[3]) for r in runs]
    our0 = [ours(r[2], r[3], dt_heading_offset=0.0) for r in runs] if args.offset_ablation else None
    dk = run_devkit(args.devkit_python, [(r[2], r[3]) for r in runs]) if have_devkit else None
    checks = [overlap_check(r[2], r[3]) for r in runs] if have_devkit else None

    lines = ["# Agreement with the official VoD devkit (`vod-tudelft` 1.0.3)", "",
             "Predictions made from the label files by `benchmarks/devkit_agreement.py` (jitter of position "
             "sigma 0.3 m in x/z and 0.15 m in y, of size 12 %, of heading 0.15 rad; 15 % dropped, 10 % "
             "duplicated, 7 % Pedestrian/Cyclist swapped, Poisson(2) false positives per frame; scores fall "
             "with the jitter; 2D boxes projected with P2), evaluated by ours (`load_pairs` + `evaluate`, "
             "what `radsim evaluate-detections --protocol vod` runs) and by "
             "`vod.evaluation.Evaluation(label_dir).evaluate(pred_dir, current_class=[0, 1, 2])` "
             "(R11; R40 from the devkit's same `do_eval`). "
             f"{args.variants} perturbation seeds per set; the tables show seed 0.", ""]
    if not have_devkit:
        lines += ["**Devkit not available in this run: only our numbers are shown.**", ""]
    max_diff = {}
    for idx, (name, v, label_dir, pred, n) in enumerate(runs):
        for a in ("entire", "corridor"):
            for m in ("3d", "bev"):
                for c in CLASSES:
                    for pi, pts in enumerate(("r11", "r40")):
                        if dk is not None:
                            d = abs(our[idx][a][m][c][pi] - devkit_value(dk[idx], a, m, c, pts))
                            key = (name, pts)
                            max_diff[key] = max(max_diff.get(key, 0.0), d)
                        if our0 is not None and dk is not None:
                            d0 = abs(our0[idx][a][m][c][pi] - devkit_value(dk[idx], a, m, c, pts))
                            key = (name, pts, "no-offset")
                            max_diff[key] = max(max_diff.get(key, 0.0), d0)
        if v != 0:
            continue
        lines += [f"## `{name}`: {label_dir} ({n} frames), seed 0", "",
                  "| area | metric | class | GT | ours R11 | devkit R11 | ours R40 | devkit R40 |",
                  "|---|---|---|---|---|---|---|---|"]
        for a in ("entire", "corridor"):
            for m in ("3d", "bev"):
                for c in CLASSES:
                    o11, o40, g = our[idx][a][m][c]
                    if dk is not None:
                        d11, d40 = (f"{devkit_value(dk[idx], a, m, c, p):.4f}" for p in ("r11", "r40"))
                    else:
                        d11 = d40 = "-"
                    lines.append(f"| {a} | {m.upper()} | {c} | {g} | {o11:.4f} | {d11} | {o40:.4f} | {d40} |")
        lines.append("")
    if dk is not None:
        lines += ["## Largest |ours - devkit| over all seeds, areas, metrics and classes (AP points)", "",
                  "| set | R11 | R40 |" + (" R11 without the +0.01 rad | R40 without |" if our0 else ""),
                  "|---|---|---|" + ("---|---|" if our0 else "")]
        for spec in args.set:
            name = spec.partition("=")[0]
            row = f"| {name} | {max_diff[(name, 'r11')]:.2e} | {max_diff[(name, 'r40')]:.2e} |"
            if our0:
                row += f" {max_diff[(name, 'r11', 'no-offset')]:.2f} | {max_diff[(name, 'r40', 'no-offset')]:.2f} |"
            lines.append(row)
        lines += ["", "IoU of every detection / GT pair, ours (float64) against the devkit's (float32): largest "
                  "|difference| per set " + ", ".join(
                      f"{spec.partition('=')[0]} {max(c['max_iou_diff'] for r, c in zip(runs, checks) if r[0] == spec.partition('=')[0]):.1e}"
                      for spec in args.set) + "; pairs on opposite sides of an IoU threshold (0.25 / 0.5):", ""]
        flips = [f"- `{r[0]}` seed {r[1]}: {f}" for r, c in zip(runs, checks) for f in c["flips"]]
        lines += (flips or ["- none"]) + [""]
        lines += [
            "## Why they differ, where they do", "",
            "- **The devkit turns every detection by 0.01 rad before the BEV / 3D IoU.** `calculate_iou_partly` "
            "adds 0.01 to `rotation_y` of its first argument (and 0.01 px to its 2D boxes), and `eval_class` calls "
            "it as `calculate_iou_partly(dt_annotations, gt_annotations, ...)`, so the detections get it. Our "
            "evaluation did not, and differed by up to the amounts in the 'without the +0.01 rad' columns (Car "
            "at IoU 0.5 most: a 0.01 rad turn changes a car's IoU by ~3e-3). `evaluate()` now applies "
            "`dt_heading_offset=0.01` by default (regression test: `tests/test_detection_devkit.py`, a case the "
            "devkit scores 0 and the plain geometric IoU 100).",
            "- **Float32.** The devkit's rotated IoU (`rotate_iou_cpu.py`) casts the boxes to float32 and works in "
            "absolute camera coordinates (tens of metres), so its IoU carries errors of up to ~1e-4 (largest "
            "|difference| above); ours is float64. A pair whose IoU lies within that of a threshold can match in "
            "one and not in the other; the pairs listed above are such cases (for the Pedestrian pair of frame "
            "00049, seed 4: the devkit gives 0.2500427 where the boxes are, 0.2499943 with both moved by the "
            "same amount to the origin; ours 0.2499943). That is the only remaining "
            "difference; it is noise in the devkit and is not reproduced.", ""]
    text = "\n".join(lines) + "\n"
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)
    Path(args.out).with_suffix(".json").write_text(json.dumps(
        {"runs": [{"set": r[0], "variant": r[1], "ours": our[i], "devkit": dk[i] if dk else None}
                  for i, r in enumerate(runs)]}, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
