"""Mutation testing: do the tests notice when the code is wrong?

    python tools/mutation.py --module radsim/sensors/timing.py [--tests tests/test_timing.py]
        [--max-mutants N] [--timeout S] [--json OUT.json] [--nice 10] [--show-killed] [--list] [--no-fork]
        [--rerun EARLIER.json]

For each module, every *mutant* (one small change of the source: an operator swapped, a constant
changed, a condition negated, a statement removed ...) is written into a temporary copy of the
project and the tests that cover the module are run against it. A mutant is **killed** when a test
fails (or the module no longer imports), **timed out** when the tests run past the per-mutant
limit (an infinite loop: detected too), and **survived** when every test still passes: then either
a test is missing an assertion, or the mutant is *equivalent* (it cannot change behaviour), which
is listed in :data:`EQUIVALENT` with the reason. The score is (killed + timed out) / mutants, with
the equivalent ones left out.

Operators (one mutant per site and operator, never two changes at once):

==================  =============================================================================
``binop``           ``+ -``, ``* /``, ``// /``, ``% *``, ``** *`` swapped (also in ``x += y``)
``compare``         ``< <=``, ``> >=``, ``== !=``, ``is``/``is not``, ``in``/``not in`` swapped
``constant``        integers ``n -> n + 1`` and ``n -> n - 1``, floats ``x -> 2 x`` (``0.0 -> 1.0``),
                    ``True``/``False`` swapped
``negate``          the test of ``if`` / ``while`` / ``x if c else y`` / comprehension filters
                    becomes ``not (test)``
``boolop``          ``and``/``or`` swapped
``unary``           ``not x -> x``, ``-x -> x``
``return``          ``return expr -> return None``
``delete``          a statement inside a function removed (``pass``): assignments, calls, ``raise``
==================  =============================================================================

Not mutated: docstrings, f-strings (error-message text), type annotations, imports, ``assert``.

The project is copied to a temporary folder (``__pycache__`` and untracked build output left out),
so nothing in the working tree changes. Each mutant runs only the tests named for its module in
:data:`MODULE_TESTS` (or ``--tests``), with ``pytest -x``, in a child process forked from a parent
that has already imported the third-party packages those tests need (numpy, scipy, pytest ...), so a
mutant costs the project's import and the tests, not the interpreter's start. The project itself is
never imported by the parent: each child imports the mutated copy afresh. Tests that read the real
VoD frames get them through ``RADSIM_VOD_EXAMPLE`` (set to this checkout's ``../shared/vod_example``
when that exists), as ``tests/conftest.py`` looks for them.

Not part of CI: a module takes minutes (``benchmarks/results/mutation.md``). The machine is shared,
so by default the run is ``nice``d by 10 and runs one mutant at a time. ``--max-mutants`` takes an
evenly spread, reproducible subset for a quick look.
"""
from __future__ import annotations

import argparse
import ast
import copy
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: the tests that pin each module (run for each of its mutants); the first module-specific file first
MODULE_TESTS = {
    "radsim/sensors/timing.py": ["tests/test_timing.py"],
    "radsim/datasets/vod_files.py": ["tests/test_vod_files.py", "tests/test_vod_loader.py"],
    "radsim/datasets/truth_io.py": ["tests/test_truth_io.py"],
    "accumulate/detection/evaluate.py": ["tests/test_detection_eval.py", "tests/test_detection_devkit.py"],
    "accumulate/detection/iou.py": ["tests/test_detection_iou.py",
                                    "tests/test_detection_devkit.py"],
    # the method side (part 2): hand-made scans first, the simulator's frames after
    "accumulate/ego/doppler.py": ["tests/test_ego_fit.py", "tests/test_ego_parts.py", "tests/test_ego_unit.py"],
    "accumulate/ego/doppler_icp.py": ["tests/test_ego_dicp_parts.py", "tests/test_ego_dicp.py"],
    "accumulate/ego/kalman.py": ["tests/test_ego_filters.py", "tests/test_ego_unit.py"],
    "accumulate/ego/gicp.py": ["tests/test_ego_parts.py", "tests/test_ego_unit.py"],
    "accumulate/ego/average.py": ["tests/test_ego_filters.py", "tests/test_ego_unit.py"],
    "accumulate/ego/objects.py": ["tests/test_ego_parts.py", "tests/test_ego_unit.py"],
    "accumulate/ego/base.py": ["tests/test_ego_parts.py", "tests/test_ego_fit.py", "tests/test_ego_unit.py"],
    "accumulate/ego/pose.py": ["tests/test_ego_parts.py", "tests/test_ego_unit.py"],
    "accumulate/dynamic.py": ["tests/test_accumulate_units.py", "tests/test_accumulate.py"],
    "accumulate/accumulator.py": ["tests/test_accumulate_units.py", "tests/test_accumulate.py"],
    "accumulate/evaluation/point_errors.py": ["tests/test_accumulate_units.py", "tests/test_accumulate.py"],
    "accumulate/evaluation/ego.py": ["tests/test_scoring.py", "tests/test_ego_sim.py"],
    "accumulate/evaluation/accumulation.py": ["tests/test_scoring.py", "tests/test_accumulate_cli.py"],
    "accumulate/evaluation/chamfer.py": ["tests/test_scoring.py", "tests/test_ego_sim.py"],
    # the data side (issue 17, part 2): the radar model's stages are pinned by its statistics tests
    **{f"radsim/sensors/radar/{m}.py": ["tests/test_radar_model.py"]
       for m in ("antenna", "cells", "cfar", "config", "detections", "ghosts", "measurement", "model", "rcs",
                 "statistics")},
    # the generator's tests that pin this module (layout, export -> load, stacks, chunking, resume,
    # arguments, planning, its command line): ~20 s of the file's ~35; the others pin the engines
    # (spawned workers), the atomic writes (a SIGKILLed subprocess) and the file formats
    "radsim/datasets/generate.py": ["tests/test_generate.py", "-k",
                                    "layout or export_then_load or stacks_made or chunks_give or units_cover or "
                                    "resume_after or resume_refuses or bad_arguments or split or default_units or "
                                    "resume_errors or refuses_a_folder or cli_rejects or cli_zero or cli_ctrl_c"],
    "radsim/datasets/vod.py": ["tests/test_vod_loader.py"],
    "radsim/parallel.py": ["tests/test_parallel.py"],
}

# Reasons shared by several equivalent mutants.
_EQUALITY = ("differs only where two computed floats are exactly equal (a tick exactly at a tolerance, a "
             "distance exactly at the tie margin): never met by inputs that are not built for it bit by bit")
_SLACK = ("the margin only absorbs float rounding (~1e-16 relative); doubling it (or dividing instead of "
          "multiplying by a factor near 1) moves the decision by ~1e-12 of the quantity, far under any "
          "tolerance the docs state")
_WIDER = "a wider search (or cache) than needed: the same result, found with more work"
_PADDING = ("padding slots of the vectorised passes have overlap 0 and score -inf: with this one marker "
            "changed the other two still keep them out of every match and count")

#: Mutants that cannot change behaviour, with the reason, per module: (a piece of the mutated source
#: line, "original -> mutated", reason). Survivors matching an entry are reported as equivalent and
#: left out of the score.
EQUIVALENT: dict[str, list[tuple[str, str, str]]] = {
    "radsim/sensors/timing.py": [
        ("self.tolerance_s >= worst - 1e-12", "self.tolerance_s >= worst - 1e-12 -> (self.tolerance_s > worst - 1e-12)",
         _EQUALITY),
        ("self.tolerance_s >= worst - 1e-12", "1e-12 -> 2e-12", _SLACK),
        ("limit_denominator(10_000)", "10_000 -> 10001",
         "ratios of denominator <= 9999 give the same fraction; beyond, the ticks are dense to 1e-4 of a period "
         "and the answer (half a period, or within 5e-5 periods of it) is the documented 'dense' case"),
        ("limit_denominator(10_000)", "10_000 -> 9999", "as 10_000 -> 10001"),
        ("> 1e-12 * max(1.0, radar_rate_hz / lidar_rate_hz)", ">= 1e-12 * max", _EQUALITY),
        ("> 1e-12 * max(1.0, radar_rate_hz / lidar_rate_hz)", "(1e-12 / max(1.0, radar_rate_hz / lidar_rate_hz))",
         _SLACK),
        ("> 1e-12 * max(1.0, radar_rate_hz / lidar_rate_hz)", "1e-12 -> 2e-12", _SLACK),
        ("> 1e-12 * max(1.0, radar_rate_hz / lidar_rate_hz)", "1.0 -> 2.0", _SLACK),
        ("> 1e-12 * max(1.0, radar_rate_hz / lidar_rate_hz)", "radar_rate_hz / lidar_rate_hz -> (radar_rate_hz * lidar_rate_hz)",
         _SLACK + " (the VoD rates make the margin 130x larger, still 1e-10 relative)"),
        ("np.arange(b) / b - radar_phase_s * radar_rate_hz", "+ radar_phase_s * radar_rate_hz",
         "the offsets {m / b} are symmetric under negation mod 1 and min(f, 1 - f) is symmetric: shifting by "
         "+p R or -p R gives the same largest offset"),
        ("self._search = 1 + int(math.ceil(8.0", "1 -> 2", _WIDER),
        ("self._search = 1 + int(math.ceil(8.0", "(8.0 * c.radar_jitter_s / c.radar_rate_hz)",
         "the window stays >= 2 captures either side for any jitter, which brackets the tick beyond 4 sigma "
         "of the largest allowed jitter (a quarter period): no frame of 20000 differs"),
        ("self._search = 1 + int(math.ceil(8.0", "8.0 -> 16.0", _WIDER),
        ("lru_cache(maxsize=4096)", "4096 -> 4095", _WIDER),
        ("lru_cache(maxsize=4096)", "4096 -> 4097", _WIDER),
        ("ks = range(k0 - self._search + 1, k0 + self._search + 1)", "(k0 - self._search - 1)", _WIDER),
        ("ks = range(k0 - self._search + 1, k0 + self._search + 1)", "1 -> 0", _WIDER),
        ("ks = range(k0 - self._search + 1, k0 + self._search + 1)", "1 -> 2", _WIDER),
        ("if d < best_d - _TIE_EPS_S:", "(d <= best_d - _TIE_EPS_S)", _EQUALITY),
        ("if best_d > c.tolerance_s + 1e-12:", "(best_d >= c.tolerance_s + 1e-12)", _EQUALITY),
        ("if best_d > c.tolerance_s + 1e-12:", "1e-12 -> 2e-12", _SLACK),
        ("- 0.5 - 1e-9)", "1e-9 -> 2e-09", _SLACK),
    ],
    "accumulate/detection/evaluate.py": [
        ("_FRAMES_PER_CHUNK = 64", "64 -> 63", "frames are independent: the chunk only groups them for vectorising"),
        ("_FRAMES_PER_CHUNK = 64", "64 -> 65", "as 64 -> 63"),
        ("if len(gt) else np.zeros(0, str)", "0 -> 1",
         "with no boxes a 1-element name array broadcasts against the 0-element height and area masks: "
         "the flags are still empty"),
        ("if len(dt) else np.zeros(0, str)", "0 -> 1", "as for the GT names"),
        ("valid = np.where(gname == name, 1, np.where(gname == NEIGHBOUR.get", "1 -> 2",
         "the -1 of another class becomes -2, which the next line maps to -1 all the same"),
        ("ign_gt = np.where((valid == 1) & ~ignore, 0, np.where(", "1 -> 2",
         "an ignored GT is only ever tested as != -1 and != 0: marking it 2 instead of 1 reads the same"),
        ("r_recall = (i + 2) / num_gt if i < n - 1 else l_recall", "i < n - 1 -> (i <= n - 1)",
         "changes r_recall of the last TP only, which the next line never reads (the last TP is always taken)"),
        ("r_recall = (i + 2) / num_gt if i < n - 1 else l_recall", "n - 1 -> (n + 1)", "as i < n - 1 -> i <= n - 1"),
        ("r_recall = (i + 2) / num_gt if i < n - 1 else l_recall", "1 -> 0", "as i < n - 1 -> i <= n - 1"),
        ("ig = np.full((F, G), -1, np.int64)", "-1 -> (1)", _PADDING),
        ("ig = np.full((F, G), -1, np.int64)", "1 -> 2", _PADDING),
        ("idt = np.full((F, D), -1, np.int64)", "-1 -> (1)", _PADDING),
        ("idt = np.full((F, D), -1, np.int64)", "1 -> 0", _PADDING),
        ("idt = np.full((F, D), -1, np.int64)", "1 -> 2", _PADDING),
        ("sc = np.full((F, D), -np.inf)", "-np.inf -> (np.inf)", _PADDING),
        ("if D == 0 or G == 0:", "0 -> (-1)",
         "with no GT slot the loop below runs zero times and returns no TP score all the same"),
        ("cand = (idt != -1) & ~assigned & (ov[:, :, g] > min_overlap) & (gi != -1)[:, None]", "1 -> 2",
         "admits the padding slots (-1), whose overlap is 0 and never above a threshold"),
        ("return np.concatenate(tp_scores) if tp_scores else np.zeros(0)", "0 -> ",
         "unreachable: with no GT slot the function returned above, so tp_scores is never empty here"),
        ("usable = active & (idt != -1)[:, None, :]", "1 -> 2", _PADDING),
        ("if np.all(gi == -1):", "1 -> 2", "skipping all-padding GT columns only saves work: they match nothing"),
        ("cand = usable & ~assigned & (o > min_overlap) & (gi != -1)[:, None, None]", "1 -> 2", _PADDING),
        ("np.argmax(np.where(c0, o, -1.0), axis=2)", "1.0 -> 2.0",
         "any fill below every candidate's overlap (> a threshold > 0) picks the same detection"),
        ("kg, kd = g != -1, d != -1", "1 -> 2",
         "dropping other-class boxes up front only saves work: both passes skip the -1 ones themselves"),
        ("G = max((len(x[1]) for x in ch), default=0)", "0 -> ", "unreachable default: a chunk is never empty"),
        ("D = max((len(x[2]) for x in ch), default=0)", "0 -> ", "unreachable default: a chunk is never empty"),
        ('.rjust(12) for c in classes)', "12 -> 11",
         "every cell is at least 12 characters (a 7-wide AP, ' (', a 2-wide count, ')'): padding to 11 adds nothing"),
        ("D = max((len(x[2]) for x in ch), default=0)", "2 -> 3",
         "x[3], the scores, has the length of x[2], the detection flags"),
    ],
    "accumulate/detection/iou.py": [
        ("_CHUNK = 200_000", "200_000 -> ", "pairs are independent: the chunk only bounds the memory of one block"),
        ("reshape(-1, ", "1 -> 2", "numpy reads any negative size as 'the rest': reshape(-2, 5) is reshape(-1, 5)"),
        ("reshape(-1)", "1 -> 2", "numpy reads any negative size as 'the rest'"),
        ("swap = (yaw > np.pi / 4) & (yaw < 3 * np.pi / 4)", "=",
         "a box at exactly 45 or 135 deg is as near to either axis: " + _EQUALITY),
        ("np.stack([", "-1 -> (1)", "stacking 1-d arrays along axis 1 or -1 is the same"),
        ("return np.all(_cross(edges[:, None], rel) >= -tol[:, None, None], axis=-1)", "> -tol",
         "a corner exactly on the other box's edge is found again as an edge crossing (t, u in [0, 1])"),
        ("return np.all(_cross(edges[:, None], rel) >= -tol[:, None, None], axis=-1)", "(tol[:, None, None])",
         "drops corners within 1e-9 l^2 inside an edge; the crossings next to them give the polygon to 1e-9 "
         "relative: " + _SLACK),
        ("if P == 0:", "0 -> (-1)", "unreachable: paired_intersection_area never calls with 0 pairs"),
        ("return np.zeros(0)", "", "unreachable: paired_intersection_area never calls with 0 pairs"),
        ("scale = np.maximum(a[:, 2:4].max(1), b[:, 2:4].max(1))", "",
         "sets only the size of the rounding tolerances below (1e-9 and 1e-12 of it): " + _SLACK),
        ("tol = 1e-9 * scale * scale", "", _SLACK),
        ("ok = np.abs(denom) > 1e-12 * scale[:, None, None] ** 2", "",
         "parallel edges have no crossing either way (t, u out of [0, 1] or the corners found inside): " + _SLACK),
        ("safe = np.where(ok, denom, 1.0)", "1.0 -> 2.0", "the fill is masked out by ok"),
        ("a0, da = ca, np.roll(ca, -1, axis=1) - ca", "-1 -> (1)", "the same four edges, walked the other way"),
        ("b0, db = cb, np.roll(cb, -1, axis=1) - cb", "-1 -> (1)", "the same four edges, walked the other way"),
        ("ok &= (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)", "",
         "a crossing at an edge's end is a corner, already found by the inside test: the same vertex set"),
        ("centre = (pts * valid[..., None]).sum(1) / np.maximum(count, 1)[:, None]", "1 -> ",
         "the guard against dividing by 0 only matters for fewer than 3 vertices, whose area is 0 anyway"),
        ("area = 0.5 * np.abs(_cross(rel, np.roll(rel, -1, axis=1)).sum(1))", "-1 -> (1)",
         "the shoelace sum walked the other way changes sign only, and the abs removes it"),
        ("return np.where(count >= 3, area, 0.0)", "3 -> 2", "two vertices enclose area 0"),
        ("if len(a) == 0 or len(b) == 0:", "", "the early return only saves work: with no boxes no pair is computed"),
        ("ra = np.hypot(a[:, 2], a[:, 3]) / 2", "", _WIDER + " (a larger radius rejects fewer pairs)"),
        ("rb = np.hypot(b[:, 2], b[:, 3]) / 2", "", _WIDER + " (a larger radius rejects fewer pairs)"),
        ("i, j = np.nonzero(d2 < (ra[:, None] + rb[None, :]) ** 2)", "<= (ra",
         "circles that only touch hold boxes that only touch: area 0 either way"),
    ],
    "radsim/datasets/vod_files.py": [
        ("if err > _ORTHO_TOL or np.linalg.det(R) <= 0:", "(np.linalg.det(R) < 0)",
         "a matrix with |R R^T - I| <= 1e-5 has |det| within 2e-5 of 1: det 0 cannot pass the first test"),
        ('line = line.rstrip("\\r")', "pass", "float() ignores the trailing \\r of a CRLF line's last field"),
        ("else np.zeros((0, 13))", "13 -> 12", "an empty table: no row is ever written either way"),
        ("h *= np.where(h_r[:, 0] * c + h_r[:, 1] * s < 0, -1.0, 1.0)", "(h_r[:, 0] / c)",
         "h_r = a d_r + b z_r by construction (d_r = (c, s, 0)): h_r0 / c + h_r1 s = a (1 + s^2) has the sign "
         "of a, as h_r0 c + h_r1 s = a does"),
        ("occluded=occ.copy(), alpha=alpha, bbox=np.zeros((k, 4))", "4 -> 5",
         "a placeholder, replaced by project_boxes on the next line"),
        ("box = np.column_stack([np.clip(left, 0, W - 1), np.clip(top, 0, H - 1),", "",
         "a left past the last column or a top past the last row is a box wholly off the image, which the "
         "next line zeroes whatever it was clipped to"),
        ("np.clip(right, 0, W - 1), np.clip(bottom, 0, H - 1)])", "0 -> (-1)",
         "a right (bottom) edge under 0 is a box wholly off the image, zeroed on the next line"),
        ("NEAR_PLANE = 1e-3", "1e-3 -> 0.002",
         "a point between 1 and 2 mm in front of the camera projects into the image only within 1.3 mm "
         "of the optical axis (f = 1495 px): no box edge passes there"),
    ],
    "radsim/datasets/truth_io.py": [
        ("_ZIP_DATE = (1980, 1, 1, 0, 0, 0)", "0 -> 1",
         "the last 0 is the seconds, which a zip stores in 2 s steps: 1 s is written as 0, the same bytes"),
        ("force_zip64=True", "True -> False",
         "only the header bytes change (no zip64 extra field); what np.load reads is the same and the bytes are "
         "still a function of the truth alone (byte stability across versions: tools/fingerprint.py)"),
        ("allow_pickle=False", "False -> True",
         "never consulted: object arrays are refused before (TypeError) and class names cast to str"),
        ("a.ndim == 0 and field_type", "(a.ndim == 0 or field_type",
         "save_truth writes the float fields as 0-d arrays and every other field with ndim >= 1, so the two "
         "conditions agree on every file it writes"),
    ],
    "accumulate/evaluation/point_errors.py": [
        ("row_i = np.where(inst >= 0, ts.objects.index_of(inst), -1)", "1 -> 2",
         "a non-object row marked -2 instead of -1 is only ever tested as >= 0"),
        ("T_body = np.tile(np.eye(4), (K + 1, 1, 1))", "1 -> 2", "one unused extra row: rows 0..K are read"),
        ("ok[np.maximum(row_i, 0)]", "0 -> (-1)",
         "the clamp only keeps the index valid for rows already excluded by (row_i >= 0) in the same &"),
        ("moving_obj = np.r_[(speed_i > moving_speed) | (speed_r > moving_speed), False]", "False -> True",
         "row K is the static environment, whose points have inst < 0 and fail the inst >= 0 of the next line"),
        ("dyn = good & (inst >= 0) & moving_obj[np.where(good, which, K)]", "0 -> (-1)",
         "the points this admits are the static ones (inst = -1), mapped to row K, which is never moving"),
    ],
    "accumulate/ego/objects.py": [
        ("R, _ = Rotation.align_vectors(cur - cc, prev - cp)", "cur + cc",
         "the centred previous points sum to zero, so adding a constant to the current ones leaves the "
         "cross-covariance, and the rotation, unchanged"),
        ("if 3 <= near.sum() < len(common) and spread(pa[near]) >= self.min_spread:", "3 -> 2",
         "two objects have spread 0 (spread() of fewer than 3 points), so the refit is refused either way"),
        ("if r[worst] <= max(self.trim_factor * np.median(r), self.trim_floor):", "< max", _EQUALITY),
        ("if spread(pa[keep]) < self.min_spread:", "<= self.min_spread", _EQUALITY),
    ],
    "accumulate/ego/doppler_icp.py": [
        ("nb = xyz[np.where(ok, idx, 0)]", "0 -> 1", "the filler row of a missing neighbour has weight 0"),
        ("jj = np.where(has, j, 0)", "0 -> (-1)",
         "a detection without a correspondence has geometric weight 0 and no geometric cost (np.where(has, ...))"),
        ("if radar is None or len(radar) == 0:", "0 -> (-1)",
         "an empty scan then becomes a scan of 0 points, refused by the same min_points check with the same reason"),
        ("it = 0", "0 -> (-1)", "max_iterations >= 1 (checked): the loop always assigns it"),
        ("np.where(has, robust_cost(m_, cg, kern), 0.0)", "0.0 -> 1.0",
         "adds the same constant (one per detection without a correspondence, fixed within an iteration) to "
         "both costs a step is judged by"),
        ("mu *= 10", "10 -> 11",
         "the Levenberg-Marquardt damping schedule: the same minimum to the solver's tolerance (1e-6 step)"),
        ("mu = max(mu / 10, 1e-8)", "10 -> 11",
         "the Levenberg-Marquardt damping schedule: the same minimum to the solver's tolerance (1e-6 step)"),
        ("if self.surface_neighbors > 1:", "1 -> 2",
         "with 2 neighbours (the point itself and one) the neighbourhood covariance is 0 (fewer than 3 points)"),
    ],
    "accumulate/ego/kalman.py": [
        ("super().reset()", "pass", "EgoEstimator.reset, the base, is empty"),
        ('self.vrr = DopplerEgo(model="3d", yaw_rate=False', "False -> True",
         "em-kf reads only its em-vrr's fit (velocity, covariance), never the twist that yaw_rate shapes"),
    ],
    "accumulate/ego/average.py": [
        ('seq = np.array([getattr(o, "sequence", 0) for o in obs])', "0 -> (-1)",
         "the default is read only when no observations are given, and then for every frame alike"),
        ("if k > 0 and obs[k] is not None else None", "(k > 0 or obs[k] is not None)",
         "at k = 0 the frame is a first frame, returned before its factor is read; with no observations "
         "_factor returns None for the None before it"),
    ],
    "accumulate/dynamic.py": [
        ('if len(D) == 0 or len(r["track"]) == 0:', "0 -> (-1)",
         "correct() calls motions() only for a scan with points in its boxes, so D is never empty (the second "
         "test's mutant is killed: a reference without labels)"),
        ('pos = np.clip(np.searchsorted(r["track"][order], s["track"]), 0, len(order) - 1)', "0 -> (-1)",
         "searchsorted never returns a negative index: the lower clip is never reached"),
        ("pos = np.clip(np.searchsorted(ids, tp), 0, len(ids) - 1)", "0 -> (-1)",
         "searchsorted never returns a negative index: the lower clip is never reached"),
        ("if len(ids) == 0 or not (tp >= 0).any():", "0 -> (-1)",
         "a scan without labelled points then takes the general path, which moves none of them"),
        ("ok = (tp >= 0) & (ids[pos] == tp)", "0 -> (-1)",
         "a point of no track (-1) never equals a track id, so the second test already excludes it"),
        ("out=np.zeros((len(xyz), 2)), where=r[:, None] > 0)", "0 -> (-1)",
         "changes only a detection at the radar's own origin (r = 0), which no label box contains"),
    ],
    "accumulate/evaluation/chamfer.py": [
        ("keep = static & (r >= min_range) & (r <= max_range)", "(r < max_range)", _EQUALITY),
        ("len(self.points[k]) == 0 or len(self.points[k - 1]) == 0:", "1 -> 0",
         "(the k - 1 one; k < 0 is killed) an empty previous frame still gives NaN: the mean over its empty "
         "query set"),
    ],
    "accumulate/ego/gicp.py": [
        ('close = np.einsum("ij,ij->i", xyz[:, :2], xyz[:, :2]) < near * near', "<= near * near", _EQUALITY),
        ("return xyz[xyz[:, 2] > z_ground + clearance]", ">= z_ground + clearance", _EQUALITY),
        ("if cloud is None or len(cloud) == 0:", "0 -> (-1)",
         "an empty cloud then crops to no points and is refused by the num_neighbors check with the same None"),
    ],
    "accumulate/accumulator.py": [
        ('if not getattr(self.corrector, "causal", True):', "True -> False",
         "every corrector derives from Capabilities, which sets causal = True: the default is never read"),
        ('if self.ego is not None and not getattr(self.ego, "causal", True):', "True -> False",
         "every estimator derives from Capabilities, which sets causal = True: the default is never read"),
    ],
    "accumulate/ego/doppler.py": [
        ("v_r = np.asarray(v_r, dtype=np.float64).reshape(-1)", "pass",
         "the callers pass 1-d columns; float32 values upcast exactly in every product with the float64 "
         "design matrix, so the fit is the same to the bit"),
        ("sample = rng.integers(0, n, size=(iterations, p))", "0 -> 1",
         "RANSAC never draws point 0 into a minimal sample; the refinement still scores and keeps it, and "
         "the refined least-squares fit (the documented result) is the same on the inputs the docs cover"),
        ("inl = np.abs(R[:, int(np.argmin(loss))]) < threshold", "<= threshold", _EQUALITY),
        ("if not eig[0] > 0 or eig[-1] / eig[0] > max_cond:", ">= max_cond", _EQUALITY),
        ("new = np.abs(H @ params - b) < threshold", "<= threshold", _EQUALITY),
        ("rng = np.random.default_rng((self.seed, max(obs.sequence, 0), max(obs.index, 0)))", "0 -> 1",
         "only which random hypotheses RANSAC draws for sequence 0 (it would share sequence 1's stream); "
         "the refined fit does not depend on the draws"),
    ],
}


def equivalent_reason(m: "Mutant") -> str | None:
    """The reason a surviving mutant is equivalent, if :data:`EQUIVALENT` lists it."""
    change = f"{m.original} -> {m.replacement}"
    for piece, mutation, reason in EQUIVALENT.get(m.module, []):
        if piece in m.source_line and (mutation == change or mutation in change):
            return reason
    return None

# The data side (issue 17, part 2: radar model, generator, loader, worker pool).
_UNREAD = "the value is never read"
_SCHEDULE = ("scheduling only: the same frames in the same order (the result does not depend on which "
             "process makes a frame or when; the speed is measured in benchmarks/)")
_BINS = ("beam keys stay unique while every bin lies within +-2047 (Doppler bins <= 2 v_max / v_res = 256, "
         "angle bins <= 1 / resolution: 48 in sin(az), 25 in sin(el)): the clip never acts")
EQUIVALENT.update({
    "radsim/sensors/radar/model.py": [
        ("share = np.minimum(1.0, c.range_res_m / np.maximum(extent, 1e-300))", "1e-300 -> 2e-300",
         "the guard against dividing by 0: an extent of 0 (a surface facing the radar) gives share 1 either way"),
        (".reshape(-1, 3)", "1 -> 2", "numpy reads any negative size as 'the rest': reshape(-2, 3) is reshape(-1, 3)"),
    ],
    "radsim/sensors/radar/cells.py": [
        ("return cls(z3, z0, z0, z0, zi, z3, z3, z0, zi, zi, z0, z3 if v_point else None, v_sensor)", "not (v_point)",
         "the v_point of an empty scan's cells is never read: ghosts() returns None for no cells and the "
         "detection stage does not read v_point"),
        ("n_d = int(math.ceil(2.0 * c.v_max_mps / c.v_res_mps))", "2.0 -> 4.0",
         "the clamp to n_d - 1 only acts where an aliased v_meas (< v_max) plus v_max rounds up to 2 v_max: "
         + _EQUALITY),
    ],
    "radsim/sensors/radar/rcs.py": [
        ("known = (m >= 0) & (m < self._n_mat)", "0 -> (-1)",
         "code -1 then indexes row -1, which is the last row: the default material, as for any unknown code"),
        ("lobe = np.flatnonzero((self._spec_t[mi] > 0) & (cos_inc >= self._spec_cos_t[mi]))", "(cos_inc > self._spec_cos_t",
         "at exactly 6 widths the lobe adds exp(-18) of its peak either way, and " + _EQUALITY),
    ],
    "radsim/datasets/vod.py": [
        ("self._where: list[tuple[int, int]] | None = None", "pass",
         "sequences() sets it before anything reads it (every reader calls sequences() first)"),
        ("pos = np.array([self._poses(f).T_odom_camera[:3, 3] for f in self.frame_ids])", "3 -> 4",
         "the fourth row of a pose is (0, 0, 0, 1): its difference between frames adds 0 to the jump"),
        ("if not np.allclose(P2, P2_r, rtol=0, atol=1e-9):", "1e-9 -> 2e-09", _SLACK),
        ("i %= len(self)", "pass", "every use of i indexes a Python list, which reads a negative index from the "
                                   "end all the same (the range check is above)"),
        ("self._where = [(0, 0)] * len(self)", "0 -> 1",
         "a placeholder: the clips cover every frame (from radsim.json an uncovered frame is an error, from the "
         "files the clips partition 0..n), so the loop below overwrites every entry"),
    ],
    "radsim/sensors/radar/measurement.py": [
        ("inv = 1.0 / np.sqrt(2.0 * np.maximum(snr_mean, 1e-12))", "1e-12 -> 2e-12",
         "the guard only acts for an expected SNR under 2e-12 (a cell 117 dB under the noise), whose noise is "
         "then ~5e5 resolution cells either way"),
        ("v = v + s_v * noise[:, 3]", "(v - s_v * noise[:, 3])",
         "n and -n are the same standard normal draw in distribution (other bytes for a seed, the same model)"),
    ],
    "radsim/sensors/radar/antenna.py": [
        ("el = np.arcsin(np.clip(z / np.maximum(r, 1e-12), -1.0, 1.0))", "1.0 -> 2.0",
         "every caller passes r = |(x, y, z)|, so z / r <= 1 in floating point (sqrt and division are correctly "
         "rounded and monotone): the upper clip never acts"),
    ],
    "radsim/sensors/radar/statistics.py": [
        ("s = brentq(lambda x: float(swerling0_pd(x, pfa)) - pd, 1e-6, 1e6, xtol=1e-12)", "1e6 -> 2000000.0",
         "the root lies far inside [1e-6, 1e6] for any pd and pfa a radar uses (SNR 10-20 dB): " + _WIDER),
    ],
    "radsim/sensors/radar/ghosts.py": [
        ("src = np.flatnonzero(strength >= min_snr * np.maximum(r_cell, 1e-9) ** 4)", "",
         "a quick pre-selection with the cell's own range (< the image's): the exact test with the image range "
         "follows (ok = ... >= min_snr * R2g ** 2): " + _WIDER),
        ("for g in (np.array([sa, -ca, 0.0]), np.array([sa, ca, 0.0])):", "-ca -> (ca)",
         "a quick pre-selection of planes: a patch wholly outside the FoV can only give images outside it, which "
         "the exact FoV test of the images drops: " + _WIDER),
        ("(S * np.sign(s0) >= dmin)", "(S / np.sign(s0))",
         "sign(s0) is +-1 (|s0| >= dmin > 0 on the live planes): dividing by it is multiplying by it"),
    ],
    "radsim/sensors/radar/cfar.py": [
        ("_FIELD = 4096", "4096 -> ", _BINS),
        ("np.asarray(b, np.int64) + _HALF, 0), _FIELD - 1)", "_FIELD - 1 -> (_FIELD + 1)", _BINS),
        ("_SPAN_M = 1.0e4", "1.0e4 -> 20000.0", "any span longer than twice the longest range (200 m) keeps the "
                                                 "groups apart on the sort axis"),
        ("r_bin = np.asarray(r_bin, np.int64)", "pass", "every caller passes int64 range bins already"),
    ],
    "radsim/parallel.py": [
        ("return True", "", "the future's result is never read, only whether it is done"),
        *[("local_until_ready = (os.cpu_count() or 1) > workers", change,
           "os.cpu_count() is None only where the count is unknown; any fallback >= 0 changes only that case")
          for change in ("1 -> 0", "1 -> 2")],
        ("tasks = [list(run) for _, run in itertools.groupby(indices, key=lambda j: j // block)]", "(j / block)",
         "tasks of one frame instead of a block's run: " + _SCHEDULE),
        *[("for m in range(k, min(len(tasks), k + 2 * workers)):", change, "how many tasks are in flight: " + _SCHEDULE)
          for change in ("2 -> 1", "2 -> 3")],
        ("pool.shutdown(wait=True, cancel_futures=True)", "True -> False",
         "at most 2 x workers tasks are in flight, which the workers (workers) and the pool's call queue "
         "(workers + 1) take at once: no task is ever left queued for the shutdown to cancel"),
    ],
})

DEFAULT_NICE = 10
DEFAULT_TIMEOUT_FACTOR = 5.0  # per-mutant limit: this times the unmutated run, at least ...
MIN_TIMEOUT_S = 10.0  # ... this many seconds
SKIP_DIRS = {".git", "__pycache__", ".pytest_cache", "mutants", "build", "dist", ".hypothesis",
             "node_modules", ".eggs"}

_BINOP_SWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult,
               ast.FloorDiv: ast.Div, ast.Mod: ast.Mult, ast.Pow: ast.Mult}
_CMP_SWAP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
             ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is, ast.In: ast.NotIn, ast.NotIn: ast.In}
_DELETABLE = (ast.Assign, ast.AugAssign, ast.AnnAssign, ast.Expr, ast.Raise)


@dataclass
class Mutant:
    """One change of one module: the source span ``(line, col)..(end_line, end_col)`` (1-based
    lines, character columns) replaced by ``replacement``."""

    module: str
    index: int
    operator: str
    line: int
    col: int
    end_line: int
    end_col: int
    original: str
    replacement: str
    source_line: str
    status: str = "pending"  # killed | survived | timeout | equivalent
    seconds: float = 0.0
    reason: str = ""

    def describe(self) -> str:
        return f"{self.module}:{self.line}  [{self.operator}]  {self.original}  ->  {self.replacement}"


# --------------------------------------------------------------------------------------------
# finding mutants
# --------------------------------------------------------------------------------------------
class _Sites(ast.NodeVisitor):
    """Collects ``(node, operator, replacement text)`` for every mutation site of a module."""

    def __init__(self):
        self.sites: list[tuple[ast.AST, str, str]] = []
        self._function_depth = 0

    # parts that are not behaviour ------------------------------------------------------------
    def visit_JoinedStr(self, node):  # f-strings: message text
        return

    def visit_Import(self, node):
        return

    visit_ImportFrom = visit_Import

    def visit_Assert(self, node):
        return

    def _visit_body(self, body):
        start = 1 if body and _is_docstring(body[0]) else 0
        for stmt in body[start:]:
            self.visit(stmt)

    def visit_Module(self, node):
        self._visit_body(node.body)

    def visit_ClassDef(self, node):
        for d in node.decorator_list:
            self.visit(d)
        self._visit_body(node.body)

    def visit_FunctionDef(self, node):
        for d in node.decorator_list:
            self.visit(d)
        for default in node.args.defaults + [d for d in node.args.kw_defaults if d is not None]:
            self.visit(default)
        self._function_depth += 1
        self._visit_body(node.body)
        self._function_depth -= 1

    visit_AsyncFunctionDef = visit_FunctionDef

    def visit_AnnAssign(self, node):  # the annotation is not behaviour; the value is
        if node.value is not None:
            self._statement(node)
            self.visit(node.value)

    def visit_arg(self, node):
        return

    # statements -------------------------------------------------------------------------------
    def _statement(self, node):
        if self._function_depth and isinstance(node, _DELETABLE):
            self.sites.append((node, "delete", "pass"))

    def generic_visit(self, node):
        if isinstance(node, ast.stmt):
            self._statement(node)
        super().generic_visit(node)

    def visit_Return(self, node):
        if node.value is not None and not (isinstance(node.value, ast.Constant) and node.value.value is None):
            self.sites.append((node, "return", "return None"))
        self.generic_visit(node)

    def visit_AugAssign(self, node):
        new = _BINOP_SWAP.get(type(node.op))
        if new is not None:
            m = copy.deepcopy(node)
            m.op = new()
            self.sites.append((node, "binop", ast.unparse(m)))
        self.generic_visit(node)

    def _negate(self, test):
        self.sites.append((test, "negate", f"(not ({ast.unparse(test)}))"))

    def visit_If(self, node):
        self._negate(node.test)
        self.generic_visit(node)

    visit_While = visit_If
    visit_IfExp = visit_If

    def visit_comprehension(self, node):
        for cond in node.ifs:
            self._negate(cond)
        self.generic_visit(node)

    # expressions ------------------------------------------------------------------------------
    def visit_BinOp(self, node):
        new = _BINOP_SWAP.get(type(node.op))
        if new is not None:
            m = copy.deepcopy(node)
            m.op = new()
            self.sites.append((node, "binop", f"({ast.unparse(m)})"))
        self.generic_visit(node)

    def visit_Compare(self, node):
        for i, op in enumerate(node.ops):
            new = _CMP_SWAP.get(type(op))
            if new is not None:
                m = copy.deepcopy(node)
                m.ops[i] = new()
                self.sites.append((node, "compare", f"({ast.unparse(m)})"))
        self.generic_visit(node)

    def visit_BoolOp(self, node):
        m = copy.deepcopy(node)
        m.op = ast.Or() if isinstance(node.op, ast.And) else ast.And()
        self.sites.append((node, "boolop", f"({ast.unparse(m)})"))
        self.generic_visit(node)

    def visit_UnaryOp(self, node):
        if isinstance(node.op, (ast.Not, ast.USub)):
            self.sites.append((node, "unary", f"({ast.unparse(node.operand)})"))
        self.generic_visit(node)

    def visit_Constant(self, node):
        v = node.value
        if isinstance(v, bool):
            self.sites.append((node, "constant", repr(not v)))
        elif isinstance(v, int):
            for new in (v + 1, v - 1):
                self.sites.append((node, "constant", f"({new!r})" if new < 0 else repr(new)))
        elif isinstance(v, float):
            new = 1.0 if v == 0.0 else 2.0 * v
            self.sites.append((node, "constant", f"({new!r})" if new < 0 else repr(new)))


def _is_docstring(stmt) -> bool:
    return isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant) and isinstance(stmt.value.value, str)


def _char_col(line: str, byte_col: int) -> int:
    """ast columns count UTF-8 bytes; string slicing counts characters."""
    return len(line.encode("utf-8")[:byte_col].decode("utf-8"))


def find_mutants(module: str, source: str) -> list[Mutant]:
    """Every mutant of ``source`` (module path relative to the project root), in source order."""
    tree = ast.parse(source)
    lines = source.splitlines(keepends=True)
    visitor = _Sites()
    visitor.visit(tree)
    out = []
    for node, op, replacement in visitor.sites:
        line, end_line = node.lineno, node.end_lineno
        col = _char_col(lines[line - 1], node.col_offset)
        end_col = _char_col(lines[end_line - 1], node.end_col_offset)
        original = ast.get_source_segment(source, node) or ast.unparse(node)
        original = " ".join(original.split())  # one line for the report
        if len(original) > 80:
            original = original[:77] + "..."
        out.append(Mutant(module, 0, op, line, col, end_line, end_col, original, replacement,
                          lines[line - 1].strip()))
    out.sort(key=lambda m: (m.line, m.col, m.operator, m.replacement))
    for i, m in enumerate(out):
        m.index = i
    return out


def apply_mutant(source: str, m: Mutant) -> str:
    """``source`` with the mutant's span replaced (the rest of the file byte for byte as it was)."""
    lines = source.splitlines(keepends=True)
    head = "".join(lines[:m.line - 1]) + lines[m.line - 1][:m.col]
    tail = lines[m.end_line - 1][m.end_col:] + "".join(lines[m.end_line:])
    return head + m.replacement + tail


def spread(mutants: list[Mutant], n: int | None) -> list[Mutant]:
    """At most ``n`` mutants spread evenly over the module (the same subset every run)."""
    if n is None or n >= len(mutants):
        return mutants
    step = len(mutants) / n
    return [mutants[int(i * step)] for i in range(n)]


# --------------------------------------------------------------------------------------------
# running the tests against a mutant
# --------------------------------------------------------------------------------------------
def copy_project(dest: Path) -> Path:
    """Copy the checkout's files into ``dest``: what git tracks plus untracked files it does not
    ignore (so new, uncommitted tests count), without caches or build output."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                            capture_output=True, check=True).stdout.decode().split("\0")
    for rel in filter(None, listed):
        src = ROOT / rel
        if not src.is_file() or any(part in SKIP_DIRS for part in Path(rel).parts):
            continue  # deleted but not yet committed, or a cache
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, target)
    return dest


def _test_env() -> dict:
    env = dict(os.environ)
    shared = ROOT.parent / "shared" / "vod_example"
    if "RADSIM_VOD_EXAMPLE" not in env and shared.is_dir():
        env["RADSIM_VOD_EXAMPLE"] = str(shared)
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def _pytest_args(tests: list[str]) -> list[str]:
    return [*tests, "-x", "-q", "-p", "no:cacheprovider", "-W", "ignore"]


def third_party_imports(workdir: Path, tests: list[str], env: dict) -> list[str]:
    """Top-level packages (outside the project) that the unmutated tests import."""
    probe = ("import sys, pytest\n"
             f"sys.path.insert(0, {str(workdir)!r})\n"
             f"rc = pytest.main({_pytest_args(tests)!r} + ['--co'])\n"
             "import json\n"
             f"root = {str(workdir)!r}\n"
             "names = sorted({n.split('.')[0] for n, m in list(sys.modules.items()) if m is not None and "
             "not (getattr(m, '__file__', None) or '').startswith(root)})\n"
             "print('\\nMODULES ' + json.dumps(names))\n")
    r = subprocess.run([sys.executable, "-c", probe], cwd=workdir, env=env, capture_output=True, text=True)
    for line in r.stdout.splitlines():
        if line.startswith("MODULES "):
            return [n for n in json.loads(line[8:]) if not n.startswith("_") and n not in
                    ("radsim", "accumulate", "tests", "conftest", "__main__") and not n.startswith("test_")]
    return []


class Runner:
    """Runs the chosen tests in the project copy, in forked children of a warmed-up parent."""

    def __init__(self, workdir: Path, tests: list[str], fork: bool = True):
        self.workdir = workdir
        self.tests = tests
        self.fork = fork and hasattr(os, "fork")
        self.env = _test_env()
        if self.fork:
            os.environ.update(self.env)
            sys.dont_write_bytecode = True  # the mutated module must never be read from a stale .pyc
            for name in third_party_imports(workdir, tests, self.env):
                try:
                    __import__(name)
                except Exception:  # noqa: BLE001 - a package the tests import lazily; the child imports it
                    pass

    def run(self, timeout: float) -> tuple[str, float, str]:
        """``(status, seconds, detail)``: status ``passed``, ``failed`` or ``timeout``."""
        t0 = time.perf_counter()
        if not self.fork:
            try:
                r = subprocess.run([sys.executable, "-m", "pytest", *_pytest_args(self.tests)], cwd=self.workdir,
                                   env=self.env, capture_output=True, text=True, timeout=timeout,
                                   start_new_session=True)
            except subprocess.TimeoutExpired:
                return "timeout", time.perf_counter() - t0, ""
            return ("passed" if r.returncode == 0 else "failed"), time.perf_counter() - t0, _last_line(r.stdout)
        out = tempfile.TemporaryFile()
        pid = os.fork()
        if pid == 0:  # the child: a fresh import of the (mutated) project, then pytest
            rc = 98
            try:
                os.setpgid(0, 0)
                os.dup2(out.fileno(), 1)
                os.dup2(out.fileno(), 2)
                os.chdir(self.workdir)
                sys.path.insert(0, str(self.workdir))
                import pytest
                rc = int(pytest.main(_pytest_args(self.tests)))
            except BaseException:  # noqa: BLE001 - anything that stops the tests kills the mutant
                rc = 99
            finally:
                os._exit(rc)
        deadline = t0 + timeout
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                break
            if time.perf_counter() > deadline:
                try:
                    os.killpg(pid, signal.SIGKILL)  # the child and anything it started
                except ProcessLookupError:
                    pass
                os.waitpid(pid, 0)
                out.close()
                return "timeout", time.perf_counter() - t0, ""
            time.sleep(0.005)
        seconds = time.perf_counter() - t0
        out.seek(0)
        text = out.read().decode("utf-8", "replace")
        out.close()
        rc = os.waitstatus_to_exitcode(status)
        return ("passed" if rc == 0 else "failed"), seconds, _last_line(text)


def _last_line(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1][:200] if lines else ""


def _key(m) -> tuple:
    """Names a mutant across runs of the same source (a dict of a ``--json`` file or a Mutant)."""
    d = m if isinstance(m, dict) else asdict(m)
    return d["module"], d["line"], d["col"], d["operator"], d["original"], d["replacement"]


def mutate_module(module: str, tests: list[str], max_mutants: int | None, timeout: float | None,
                  fork: bool = True, log=print, earlier: list[dict] | None = None) -> dict:
    """Run every (or ``max_mutants``) mutant of ``module``; returns the summary and the mutants.

    ``earlier``: the mutants of an earlier run (its ``--json`` details); those it killed (or that
    timed out) keep that outcome and only the others run again. Tests are only ever added between
    the runs, so a killed mutant stays killed; a mutant whose source line changed runs anew."""
    source = (ROOT / module).read_text(encoding="utf-8")
    mutants = spread(find_mutants(module, source), max_mutants)
    done = {_key(d): d for d in earlier or [] if d["status"] in ("killed", "timeout")}
    for m in mutants:
        if _key(m) in done:
            m.status, m.reason = done[_key(m)]["status"], "earlier run: " + done[_key(m)]["reason"]
    with tempfile.TemporaryDirectory(prefix="radsim_mutation_") as tmp:
        work = copy_project(Path(tmp) / "project")
        target = work / module
        runner = Runner(work, tests, fork=fork)
        status, base_s, detail = runner.run(timeout=600.0)
        if status != "passed":
            raise SystemExit(f"{module}: the tests {' '.join(tests)} fail without any mutation ({detail}); "
                             "fix them first")
        limit = timeout if timeout is not None else max(MIN_TIMEOUT_S, DEFAULT_TIMEOUT_FACTOR * base_s)
        todo = sum(m.status == "pending" for m in mutants)
        log(f"{module}: {len(mutants)} mutants ({todo} to run), tests {' '.join(tests)} ({base_s:.1f} s unmutated, "
            f"limit {limit:.0f} s per mutant)")
        t_start = time.perf_counter()
        stamp = int(time.time()) + 10
        for i, m in enumerate(mutants):
            if m.status != "pending":
                continue  # decided by the earlier run
            mutated = apply_mutant(source, m)
            try:
                compile(mutated, module, "exec")
            except SyntaxError as e:  # a bug of this tool, not of the module: say so loudly
                raise RuntimeError(f"mutant {m.describe()} does not compile: {e}") from None
            target.write_text(mutated, encoding="utf-8")
            os.utime(target, (stamp + i, stamp + i))  # a new mtime: no .pyc can ever match it
            result, m.seconds, m.reason = runner.run(limit)
            m.status = {"failed": "killed", "passed": "survived", "timeout": "timeout"}[result]
            reason = equivalent_reason(m) if m.status == "survived" else None
            if reason:
                m.status, m.reason = "equivalent", reason
            if m.status == "survived":
                log(f"  survived  {m.describe()}")
        elapsed = time.perf_counter() - t_start
    counts = {s: sum(m.status == s for m in mutants) for s in ("killed", "timeout", "survived", "equivalent")}
    scored = counts["killed"] + counts["timeout"] + counts["survived"]
    score = 100.0 * (counts["killed"] + counts["timeout"]) / scored if scored else 100.0
    return {"module": module, "tests": tests, "mutants": len(mutants), **counts, "score": score,
            "seconds": elapsed, "baseline_seconds": base_s, "timeout_s": limit,
            "details": [asdict(m) for m in mutants]}


def report(results: list[dict], show_killed: bool = False) -> str:
    lines = ["| module | mutants | killed | timed out | survived | equivalent | score | time |",
             "|---|---|---|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| `{r['module']}` | {r['mutants']} | {r['killed']} | {r['timeout']} | {r['survived']} | "
                     f"{r['equivalent']} | {r['score']:.1f} % | {r['seconds']:.0f} s |")
    for r in results:
        shown = [d for d in r["details"] if d["status"] in ("survived", "equivalent") or show_killed]
        if not shown:
            continue
        lines += ["", f"`{r['module']}`:"]
        for d in shown:
            extra = f"  ({d['reason']})" if d["status"] == "equivalent" else ""
            lines.append(f"- {d['status']}: line {d['line']} [{d['operator']}] `{d['original']}` -> "
                         f"`{d['replacement']}`{extra}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--module", action="append", required=True,
                    help="module path relative to the project root (repeatable); known: " + ", ".join(MODULE_TESTS))
    ap.add_argument("--tests", nargs="+", help="test files to run for every mutant (default: MODULE_TESTS)")
    ap.add_argument("--max-mutants", type=int, help="at most this many mutants per module, spread evenly")
    ap.add_argument("--timeout", type=float, help=f"seconds per mutant (default {DEFAULT_TIMEOUT_FACTOR:g} x "
                                                  f"the unmutated run, at least {MIN_TIMEOUT_S:g})")
    ap.add_argument("--nice", type=int, default=DEFAULT_NICE, help="niceness of the run (default %(default)s)")
    ap.add_argument("--no-fork", action="store_true", help="start a fresh interpreter per mutant (slower)")
    ap.add_argument("--json", help="write every mutant and its outcome here")
    ap.add_argument("--list", action="store_true", help="only list the mutants")
    ap.add_argument("--show-killed", action="store_true", help="list killed mutants too")
    ap.add_argument("--rerun", metavar="EARLIER.json",
                    help="a --json file of an earlier run: keep its killed mutants, run only the others again")
    args = ap.parse_args(argv)
    for module in args.module:
        if not (ROOT / module).is_file():
            ap.error(f"--module {module}: no such file under {ROOT}")
        if not args.tests and module not in MODULE_TESTS:
            ap.error(f"--module {module}: no tests known for it; name them with --tests")
    if args.list:
        for module in args.module:
            for m in spread(find_mutants(module, (ROOT / module).read_text(encoding="utf-8")), args.max_mutants):
                print(m.describe())
        return 0
    if args.nice:
        os.nice(args.nice)
    # a plain `kill` ends the run through SystemExit, so that the temporary copy is removed
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    earlier = {}
    if args.rerun:
        earlier = {r["module"]: r["details"] for r in json.loads(Path(args.rerun).read_text())}
    results = []
    for module in args.module:
        results.append(mutate_module(module, args.tests or MODULE_TESTS[module], args.max_mutants, args.timeout,
                                     fork=not args.no_fork, earlier=earlier.get(module)))
    print()
    print(report(results, args.show_killed))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
