"""The main job (`radsim demo`) end to end on a tiny drive."""
import csv

from radsim.cli import main


def test_demo_writes_a_report_with_every_method(tmp_path):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--frames", "8", "--scans", "3", "--quiet"]) == 0
    report = (out / "report.md").read_text()
    assert "## Ego-motion" in report and "accumulation" in report
    for name in ("translation.png", "bev_3scans.png", "ego_results.csv", "accumulation_results.csv"):
        assert (out / name).stat().st_size > 0
    ego = {r["method"]: r for r in csv.DictReader(open(out / "ego_results.csv"))}
    assert {"em-p", "em-g-lidar", "em-vrr", "em-so", "em-oracle", "no-correction"} <= set(ego)
    assert float(ego["em-oracle"]["rpe_trans_median_m"]) < 1e-9  # the upper bound is exact
    acc = list(csv.DictReader(open(out / "accumulation_results.csv")))
    oracle = next(r for r in acc if r["ego"] == "em-oracle" and r["dyn"] == "dyn-oracle")
    assert float(oracle["static_err_median_m"]) < 1e-6 and float(oracle["dynamic_err_median_m"]) < 1e-6
    assert {r["dyn"] for r in acc} >= {"none", "dyn-gt", "dyn-vrr", "dyn-oracle"}


class HalfDoppler:
    """A duck-typed estimator (no base class): em-vrr's motion, halved. Given as module:Class."""

    name = "em-half"

    def __init__(self):
        from accumulate import make_estimator

        self.vrr = make_estimator("em-vrr")

    def reset(self):
        self.vrr.reset()

    def estimate_sequence(self, observations):
        from accumulate import EgoEstimate
        from radsim.geometry import scale_motion

        return [EgoEstimate(None if e.T_cur_prev is None else scale_motion(e.T_cur_prev, 0.5), e.reason)
                for e in self.vrr.estimate_sequence(observations)]


def test_demo_takes_named_and_module_class_methods(tmp_path):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--frames", "6", "--scans", "3", "--quiet",
                 "--ego", "em-p", f"{__name__}:HalfDoppler", "--dyn", "none", "dyn-gt?margin=0.3"]) == 0
    ego = [r["method"] for r in csv.DictReader(open(out / "ego_results.csv"))]
    assert ego == ["em-p", "em-half", "no-correction"]
    acc = {(r["ego"], r["dyn"]) for r in csv.DictReader(open(out / "accumulation_results.csv"))}
    assert acc == {(e, d) for e in ("em-p", "em-half") for d in ("none", "dyn-gt?margin=0.3")}
