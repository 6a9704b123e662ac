"""Compact reprs of the frame types: a few lines of shapes, counts and times, never the arrays."""
import numpy as np

from radsim.frame import FALSE_ALARM, GHOST, STATIC, Frame, Labels, ObjectStates, Observation, Poses, Truth
from radsim.geometry import make_T
from radsim.sensors.rig import SensorRig


def _frame(with_truth=True) -> Frame:
    labels = Labels(np.array(["Car", "Pedestrian", "Car"]), np.arange(3), np.zeros((3, 3)), np.ones((3, 3)),
                    np.zeros(3))
    poses = Poses(make_T(t=[1.0, 2.0, 3.0]), make_T(t=[-750.0, 1020.0, 3.0]), make_T(t=[594300.0, 5761800.0, 3.0]))
    obs = Observation(3, 7, 0.7, np.zeros((312, 7), np.float32), np.zeros((1000, 4), np.float32), labels,
                      SensorRig().calibration, poses, radar_timestamp=0.6923, frame_id="00107")
    if not with_truth:
        return Frame(obs)
    inst = np.array([0, 0, 1, 2, 2] + [STATIC] * 300 + [FALSE_ALARM] * 6 + [GHOST], np.int64)
    objects = ObjectStates(np.arange(4), np.array(["Car", "Car", "Cyclist", "Car"]), np.ones((4, 3)),
                           np.tile(np.eye(4), (4, 1, 1)), np.zeros((4, 3)), np.zeros((4, 3)))
    truth = Truth(0.6923, np.eye(4), np.zeros(3), np.zeros(3), inst, np.zeros((312, 3)), np.zeros((312, 3)),
                  0.7, np.eye(4), np.zeros(1000, np.int64), objects)
    return Frame(obs, truth)


def test_frame_repr_states_the_key_facts_in_three_lines():
    text = repr(_frame())
    lines = text.splitlines()
    assert len(lines) == 3 and len(text) < 400, text
    assert lines[0] == "Frame(sequence 3, index 7, t 0.7000 s, frame 00107"
    assert lines[1] == ("  observation: radar 312 x 7, lidar 1000 x 4, 3 labels (Car 2, Pedestrian 1), "
                        "radar stamp 0.6923 s")
    assert lines[2] == ("  truth: radar captured at 0.6923 s: 312 points (on objects 5, static 300, false alarms 6, "
                        "ghosts 1); lidar at 0.7000 s: 1000 points; 4 objects)")
    assert str(_frame()) == text  # print(frame) shows the same


def test_real_frame_says_it_has_no_truth():
    assert repr(_frame(with_truth=False)).endswith("truth: none (real data))")


def test_reprs_of_the_parts():
    f = _frame()
    assert repr(f.observation) == ("Observation(sequence 3, index 7, t 0.7000 s, frame 00107; radar 312 x 7, "
                                   "lidar 1000 x 4, 3 labels (Car 2, Pedestrian 1), radar stamp 0.6923 s)")
    assert repr(f.labels) == "Labels(3 boxes (Car 2, Pedestrian 1))"
    assert repr(Labels.empty()) == "Labels(0 boxes)"
    assert repr(f.truth.objects) == "ObjectStates(4 objects (Car 3, Cyclist 1))"
    assert repr(f.poses) == ("Poses(camera at (1.00, 2.00, 3.00) m in odom, (-750.00, 1020.00, 3.00) m in map, "
                             "(594300.00, 5761800.00, 3.00) m in UTM)")
    # VoD's radar sits ~1 m below and 1.4 m ahead of the camera (camera frame: x right, y down, z ahead)
    assert repr(f.calib) == ("Calibration(radar at (0.05, 0.98, 1.44) m and lidar at (0.15, -0.46, -0.92) m "
                             "in the camera frame, P2 fx 1495.5 px)")
    assert repr(f.truth).startswith("Truth(radar captured at 0.6923 s: 312 points")


def test_many_classes_are_cut_to_the_commonest():
    cls = np.array(["Car"] * 5 + ["truck"] * 3 + ["rider", "bicycle", "motor", "Cyclist"])
    labels = Labels(cls, np.arange(12), np.zeros((12, 3)), np.ones((12, 3)), np.zeros(12))
    assert repr(labels) == "Labels(12 boxes (Car 5, truck 3, Cyclist 1, bicycle 1, 2 more classes))"


def test_simulated_frame_repr_is_short():
    """A real simulated frame (lidar on: ~64k points, ~70 objects) prints in three short lines,
    where the dataclass repr printed every array."""
    from radsim import Simulator

    f = Simulator("urban", seed=0, frames=1, lidar=True).frame(0)
    text = repr(f)
    assert len(text.splitlines()) == 3 and len(text) < 400, text
    assert "[" not in text and "array" not in text
    assert f"radar {len(f.radar)} x 7" in text and f"lidar {len(f.lidar)} x 4" in text
    assert f"{len(f.truth.objects)} objects" in text and f"{f.truth.radar_capture_time:.4f} s" in text
