"""Shared helpers of the ego-motion tests on the simulator."""
import numpy as np

from accumulate.ego import make_estimator
from accumulate.ego.oracle import exact_motion
from radsim.geometry import relative_pose_error
from radsim.simulator import Simulator


def frames_of(scenario, n, **kw):
    """The ``n`` frames of ``Simulator(scenario, seed=0, frames=n, **kw)``."""
    sim = Simulator(scenario, seed=0, frames=n, **kw)
    return [sim.frame(i) for i in range(len(sim))]


def motion_errors(name, frames, **options):
    """Per-pair (translation m, rotation deg) errors of estimator ``name`` against the exact
    motion, and its estimates; asserts the first frame has none and every other one has one."""
    est = make_estimator(name, **options).estimate_sequence([f.observation for f in frames])
    assert est[0].reason == "first frame"
    out = []
    for a, b, e in zip(frames, frames[1:], est[1:]):
        assert e.ok, (name, e.reason)
        t, r = relative_pose_error(e.T_cur_prev, exact_motion(a.truth, b.truth))
        out.append((t, np.rad2deg(r)))
    return np.array(out), est
