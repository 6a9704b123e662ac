"""Stream frames from the Gymnasium environment and score your own ego-motion estimator.

    python examples/stream_env.py                       # a 20-line Doppler estimator, 20 steps
    python examples/stream_env.py --estimator em-vrr    # any estimator of accumulate.ego
    python examples/stream_env.py --env radsim/Intersection-v0 --steps 40 --render bev.png

Each step the agent has the newest radar scan and returns its estimate of the radar's motion
since the previous scan, T_cur_prev, as [tx, ty, tz, rx, ry, rz]; the reward is minus its error
against the exact simulated motion (trans_m + rotation_weight * rot_rad). Replace
``DopplerEstimator`` with your own: it only sees the observation.
"""
from __future__ import annotations

import argparse
import time

import gymnasium
import numpy as np

import radsim  # noqa: F401  (registers the environments)
from radsim.env import to_observation
from radsim.geometry import vec6_from_T


class DopplerEstimator:
    """The radar's velocity from v_r alone (static points: v_r = -u . v), times the frame interval.

    Least squares with two rounds of outlier rejection (moving objects, ghosts); no rotation.
    """

    def __init__(self, inlier_mps: float = 0.3):
        self.inlier_mps = inlier_mps
        self.prev_time = None

    def __call__(self, obs) -> np.ndarray:
        n = int(obs["num_points"])
        xyz, v_r = obs["radar"][:n, :3].astype(np.float64), obs["radar"][:n, 4].astype(np.float64)
        t = float(obs["timestamp"])
        dt, self.prev_time = (None if self.prev_time is None else t - self.prev_time), t
        if dt is None or n < 3:
            return np.zeros(6)  # first frame (the env ignores this action) or nothing to fit
        u = xyz / np.maximum(np.linalg.norm(xyz, axis=1, keepdims=True), 1e-9)
        keep = np.ones(n, bool)
        for _ in range(3):
            v = np.linalg.lstsq(-u[keep], v_r[keep], rcond=None)[0]
            keep = np.abs(v_r + u @ v) < (self.inlier_mps if _ else 5 * self.inlier_mps)
            if keep.sum() < 3:
                return np.zeros(6)
        # the radar moved by v * dt, so previous-frame points appear shifted by -v * dt
        return np.concatenate([-v * dt, np.zeros(3)])


class AccumulateEstimator:
    """Any ``accumulate.ego`` estimator (they take radsim Observations) behind the same call."""

    def __init__(self, name: str, calib):
        from accumulate.ego import make_estimator

        self.est, self.calib, self.k, self.last = make_estimator(name), calib, 0, np.zeros(6)

    def __call__(self, obs) -> np.ndarray:
        e = self.est.update(to_observation(obs, self.calib, index=self.k))
        self.k += 1
        if e.T_cur_prev is not None:  # no estimate (first frame, too few points): repeat the last
            self.last = vec6_from_T(e.T_cur_prev)
        return self.last


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="radsim/Urban-v0")
    ap.add_argument("--steps", type=int, default=20, help="steps to run (default 20)")
    ap.add_argument("--frames", type=int, default=50, help="frames per episode (default 50)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--estimator", default="doppler", help="'doppler' (this file), 'zero', or an accumulate.ego name")
    ap.add_argument("--render", metavar="PNG", help="save the last bird's-eye view here")
    args = ap.parse_args(argv)

    env = gymnasium.make(args.env, frames=args.frames, render_mode="rgb_array" if args.render else None)

    def new_estimator():
        if args.estimator == "doppler":
            return DopplerEstimator()
        if args.estimator == "zero":
            return lambda obs: np.zeros(6)
        return AccumulateEstimator(args.estimator, env.unwrapped.calibration)

    t0 = time.perf_counter()
    obs, info = env.reset(seed=args.seed)
    estimator = new_estimator()
    rewards, trans, rot = [], [], []
    for step in range(1, args.steps + 1):
        action = estimator(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        if info["scored"]:
            rewards.append(reward)
            trans.append(info["trans_error_m"])
            rot.append(info["rot_error_rad"])
            print(f"step {step:3d}  frame {info['frame_index']:3d}  reward {reward:8.4f}  "
                  f"trans {info['trans_error_m']:.4f} m  rot {np.degrees(info['rot_error_rad']):.3f} deg")
        if terminated or truncated:
            if args.render:
                break
            obs, info = env.reset()
            estimator = new_estimator()
    dt = time.perf_counter() - t0
    if args.render:
        import matplotlib.image

        matplotlib.image.imsave(args.render, env.render())
        print(f"wrote {args.render}")
    if rewards:
        print(f"{args.estimator}: {len(rewards)} scored steps, mean reward {np.mean(rewards):.4f}, "
              f"mean trans {np.mean(trans):.4f} m, mean rot {np.degrees(np.mean(rot)):.3f} deg, "
              f"{dt / args.steps * 1e3:.0f} ms/step")
    else:
        print("no scored steps (the first step of an episode is never scored); mean reward n/a")
    env.close()


if __name__ == "__main__":
    main()
