"""Gymnasium environment: stream simulated radar frames, act with an ego-motion estimate, be scored.

::

    import gymnasium, radsim
    env = gymnasium.make("radsim/Urban-v0", frames=50)          # simulator options as keywords
    obs, info = env.reset(seed=0)
    while True:
        action = my_estimator(obs)                               # T_cur_prev of obs as 6 floats
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break

See :class:`RadarEgoMotionEnv` for the spaces, the reward and the episode, and ``docs/env.md``.
"""
from __future__ import annotations

import copy
from dataclasses import fields, is_dataclass

import gymnasium
import numpy as np
from gymnasium import spaces

from .frame import Calibration, Frame, Labels, Observation, Poses, Truth
from .geometry import T_from_vec6, inv_T, relative_pose_error

#: default weight of the rotation error in the reward (metres per radian): a rotation error of
#: theta moves a point at 10 m range by ~10 * theta metres, about where VoD's radar sees most
ROTATION_WEIGHT = 10.0
#: action bounds: translation (m) per frame, rotation-vector components (rad)
MAX_TRANSLATION = 20.0
MAX_ROTATION = np.pi
#: padded radar rows when the radar model has no report cap
DEFAULT_MAX_POINTS = 4096


def _value_equal(a, b) -> bool:
    """Equality by value through dataclasses and arrays (NaN equals NaN)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return (a.shape == b.shape and a.dtype == b.dtype
                and bool(np.array_equal(a, b, equal_nan=a.dtype.kind in "fc")))
    if is_dataclass(a):
        return all(_value_equal(getattr(a, f.name), getattr(b, f.name)) for f in fields(a))
    if isinstance(a, float):
        return a == b or (a != a and b != b)
    return bool(a == b)


class _ValueEq:
    def __eq__(self, other):
        return isinstance(other, type(self)) and _value_equal(self, other)

    __hash__ = None


class InfoTruth(_ValueEq, Truth):
    """A :class:`radsim.frame.Truth` that compares by value (so Gymnasium's checks can compare infos)."""


class InfoLabels(_ValueEq, Labels):
    """A :class:`radsim.frame.Labels` that compares by value."""


def _rebox(obj, cls):
    return cls(**{f.name: copy.deepcopy(getattr(obj, f.name)) for f in fields(obj)})


class RadarEgoMotionEnv(gymnasium.Env):
    """Estimate the radar's ego-motion, frame by frame, in a simulated traffic scene.

    ## Description

    Each episode is one simulated sequence (:class:`radsim.Simulator`): a scenario (``"urban"``,
    ``"straight"``, ``"intersection"``) seeded from :attr:`np_random`, driven by the ego car with
    a VoD-like 3+1D radar (13 Hz capture, 10 Hz delivery), optional 64-beam lidar and noisy
    odometry. The agent sees the frames in order and, after each, states how the radar moved
    since the previous frame. It is scored against the exact simulated motion.

    ## Action Space

    ``Box(-b, b, (6,), float32)``: the agent's estimate of ``T_cur_prev``, the radar's motion from
    the previous frame to the **current** frame (the one in the observation the agent just got),
    as ``[tx, ty, tz, rx, ry, rz]``: translation (m) and rotation vector (rad), so that
    ``T_from_vec6(action)`` maps points of the previous radar frame into the current one.
    ``b`` = 20 m for the translation, pi for the rotation components. Any float array of 6 values
    is accepted (not clipped); a non-finite action raises ``ValueError``.

    ## Observation Space

    A ``Dict`` (``observation_mode="padded"``, the default, for RL libraries):

    * ``radar``: ``Box(-inf, inf, (max_points, 7), float32)``, the scan in VoD columns x, y, z,
      RCS, v_r, v_r_compensated, time, radar frame; rows from ``num_points`` on are 0.
    * ``num_points``: ``Box(0, max_points, (), int64)``, the valid rows of ``radar``.
    * ``T_odom_camera``: ``Box(-inf, inf, (4, 4), float64)``, the odometry pose of the camera as a
      4x4 matrix in VoD's odom frame (with the odometry noise model).
    * ``T_camera_radar``: ``Box(-inf, inf, (4, 4), float64)``, the radar extrinsics (constant).
    * ``timestamp``: ``Box(0, inf, (), float64)``, the delivery time (s).
    * with ``lidar=True`` also ``lidar`` (``Box(-inf, inf, (max_lidar_points, 4), float32)``: x, y,
      z, reflectance, lidar frame), ``num_lidar_points`` and ``T_camera_lidar``.

    With ``observation_mode="sequence"``, ``radar`` (and ``lidar``) are
    ``Sequence(Box(-inf, inf, (7,), float32), stack=True)``: an ``(N, 7)`` array of exactly the
    scan's points (``num_points`` stays, equal to N). ``spaces.flatdim`` fails on a Sequence, so
    RL libraries need the padded form; ``AsyncVectorEnv`` needs ``shared_memory=False`` with it.
    A padded scan with more than ``max_points`` points keeps the first ``max_points`` rows
    (``info["radar_dropped"]`` counts the rest); with the default radar (800 reports at most)
    nothing is dropped.

    ## Rewards

    ``reward = -(e_t + rotation_weight * e_r)`` where ``(e_t, e_r)`` is the relative pose error
    of the action against the exact ``T_cur_prev = inv(T_world_radar_cur) @ T_world_radar_prev``
    (both at the radar capture times): ``e_t`` the translation (m) and ``e_r`` the rotation angle
    (rad) of ``inv(T_cur_prev) @ T_from_vec6(action)`` (:func:`radsim.geometry.relative_pose_error`).
    ``rotation_weight`` defaults to 10 m/rad. A perfect estimate scores 0; rewards are <= 0.
    The **first step** of an episode has no previous frame to move from: its action is ignored,
    its reward is 0 and ``info["scored"]`` is False.

    ## Starting State

    ``reset(seed=s)`` seeds :attr:`np_random`, draws the simulator seed from it
    (``int(np_random.integers(2**31))``, or takes ``options={"simulator_seed": k}`` to replay
    ``Simulator(scenario, seed=k)`` exactly) and returns frame 0. The same seed gives the same
    episode, bit for bit.

    ## Episode End

    An episode of ``frames`` frames has ``frames`` steps: step ``k`` (1-based) scores the estimate
    for frame ``k - 1`` and returns frame ``k``. The step after the last frame scores its
    estimate and returns ``terminated=True`` with the last frame's observation repeated.
    ``truncated`` is only set by a ``TimeLimit`` wrapper (``gymnasium.make(...,
    max_episode_steps=n)``); the registered ids set no limit, the sequence length ends episodes.

    ## Info

    After ``reset`` and every ``step`` (describing the frame in the returned observation):
    ``frame_index``, ``sequence``, ``simulator_seed``, ``truth`` (an :class:`radsim.frame.Truth`:
    exact radar capture time and pose, velocities, per-point instance and noise-free positions,
    every object's state), ``labels`` (:class:`radsim.frame.Labels`, radar frame), ``radar_dropped``.
    After ``step`` also: ``scored`` (False on the first step), ``T_cur_prev`` (the exact 4x4 motion
    this step's action was scored against; None when not scored), ``trans_error_m`` and
    ``rot_error_rad`` (None when not scored). The info is for scoring: an agent that reads it cheats.

    ## Arguments

    ``gymnasium.make("radsim/Urban-v0", frames=50, lidar=False, ...)``; the ids
    ``radsim/Urban-v0``, ``radsim/Straight-v0``, ``radsim/Intersection-v0`` fix ``scenario``.

    * ``scenario``: preset name (``"urban"``, ``"straight"``, ``"intersection"``, ``"campus"``,
      ``"old_town"``).
    * ``spec``: a spec file (``"drive.toml"``), a dict of its tables or a :class:`radsim.specs.Spec`:
      your own scene and sensors (``docs/specs.md``), checked at once with every problem named. Its
      ``[scenario]`` replaces the id's preset (a spec without one drives the id's preset with the
      spec's sensors); keywords given here are laid over it.
    * ``frames``: frames per episode (default 50, i.e. 5 s); None = the scenario's full duration.
    * ``lidar``: simulate and observe the lidar (default False: it is the slow part; with a spec,
      its ``[lidar]`` table's ``enabled`` when it says).
    * ``observation_mode``: ``"padded"`` (default) or ``"sequence"``.
    * ``max_points``: padded radar rows (default: the radar model's report cap, 800 for ``"vod"``).
    * ``max_lidar_points``: padded lidar rows (default: the lidar's beam count, an upper bound).
    * ``rotation_weight``: metres per radian in the reward (default 10).
    * ``render_mode``: None or ``"rgb_array"`` (bird's-eye view, see :func:`radsim.render.bev_image`).
    * ``render_size`` ``(H, W)`` and ``render_extent`` ``(x_min, x_max, y_min, y_max)`` (m, radar frame).
    * everything else reaches :class:`radsim.Simulator`: ``radar``, ``timing``, ``odometry``,
      ``labels``, ``lidar_config``, ``radar_rays``, ``raycaster``, ``rig``, ``sequence`` and the
      scenario preset's options (``duration``, ``speed_kmh``, ``actors``, ...). ``seed`` is not
      an argument: seed through ``reset(seed=)``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, scenario: str = "urban", *, spec=None, frames: int | None = 50, lidar: bool | None = None,
                 observation_mode: str = "padded", max_points: int | None = None,
                 max_lidar_points: int | None = None, rotation_weight: float = ROTATION_WEIGHT,
                 render_mode: str | None = None, render_size=None, render_extent=None,
                 **simulator_options):
        from .render import DEFAULT_EXTENT, DEFAULT_SIZE
        from .simulator import Simulator
        from .specs.spec import Spec, read

        if "seed" in simulator_options:
            raise TypeError("RadarEgoMotionEnv takes no seed argument: seed episodes with reset(seed=...), "
                            "or replay one simulator seed with reset(options={'simulator_seed': k})")
        if observation_mode not in ("padded", "sequence"):
            raise ValueError(f"observation_mode must be 'padded' or 'sequence', got {observation_mode!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if not (np.isfinite(rotation_weight) and rotation_weight >= 0):
            raise ValueError(f"rotation_weight must be a finite number >= 0, got {rotation_weight!r}")
        self._spec = None
        if spec is not None:
            if isinstance(spec, Spec):
                self._spec = spec
                lidar = spec.lidar if lidar is None else lidar
            else:
                data, folder, name = read(spec)
                data.setdefault("scenario", {"preset": scenario})  # no [scenario]: the id's preset
                self._spec = Spec.from_dict(data, folder, name)
                if lidar is None and isinstance(data.get("lidar"), dict):
                    lidar = data["lidar"].get("enabled", True)
            scenario = self._spec.scenario.name
        self.scenario = scenario
        self.frames = frames
        self.lidar = bool(lidar)
        self.observation_mode = observation_mode
        self.rotation_weight = float(rotation_weight)
        self.render_mode = render_mode
        self.render_size = tuple(DEFAULT_SIZE if render_size is None else render_size)
        self.render_extent = tuple(DEFAULT_EXTENT if render_extent is None else render_extent)
        self._simulator_cls = Simulator
        self._options = dict(simulator_options)

        # One simulator up front: validates every option now and sizes the spaces.
        self._sim = self._make_simulator(0)
        self._sim_seed = 0
        cap = getattr(getattr(self._sim.radar_model, "config", None), "max_reports", None)
        self.max_points = int(max_points if max_points is not None else (cap or DEFAULT_MAX_POINTS))
        self.max_lidar_points = int(max_lidar_points if max_lidar_points is not None else len(self._sim.lidar))
        if self.max_points < 1 or self.max_lidar_points < 1:
            raise ValueError("max_points and max_lidar_points must be >= 1")
        self.calibration: Calibration = self._sim.rig.calibration
        self._T_radar_lidar = inv_T(self.calibration.T_camera_radar) @ self.calibration.T_camera_lidar
        from .render import ego_footprint_box

        self._ego_box = ego_footprint_box(inv_T(self._sim.rig.T_ego_radar))

        b = np.array([MAX_TRANSLATION] * 3 + [MAX_ROTATION] * 3, dtype=np.float32)
        self.action_space = spaces.Box(-b, b, dtype=np.float32)
        self.observation_space = self._make_observation_space()

        self._frame: Frame | None = None
        self._j = -1
        self._done = True

    # --- spaces ------------------------------------------------------------------------------
    def _make_observation_space(self) -> spaces.Dict:
        def cloud(n, cols):
            if self.observation_mode == "sequence":
                return spaces.Sequence(spaces.Box(-np.inf, np.inf, (cols,), np.float32), stack=True)
            return spaces.Box(-np.inf, np.inf, (n, cols), np.float32)

        big = np.iinfo(np.int64).max
        count_hi = self.max_points if self.observation_mode == "padded" else big
        d = {
            "radar": cloud(self.max_points, 7),
            "num_points": spaces.Box(0, count_hi, (), np.int64),
            "T_odom_camera": spaces.Box(-np.inf, np.inf, (4, 4), np.float64),
            "T_camera_radar": spaces.Box(-np.inf, np.inf, (4, 4), np.float64),
            "timestamp": spaces.Box(0.0, np.inf, (), np.float64),
        }
        if self.lidar:
            d["lidar"] = cloud(self.max_lidar_points, 4)
            d["num_lidar_points"] = spaces.Box(
                0, self.max_lidar_points if self.observation_mode == "padded" else big, (), np.int64)
            d["T_camera_lidar"] = spaces.Box(-np.inf, np.inf, (4, 4), np.float64)
        return spaces.Dict(d)

    # --- simulator ---------------------------------------------------------------------------
    def _make_simulator(self, sim_seed: int):
        source = self.scenario if self._spec is None else self._spec
        return self._simulator_cls(source, seed=int(sim_seed), frames=self.frames, lidar=self.lidar,
                                   **copy.deepcopy(self._options))

    @property
    def simulator(self):
        """The :class:`radsim.Simulator` of the current episode (frames are pure functions of it)."""
        return self._sim

    @property
    def frame(self) -> Frame | None:
        """The full :class:`radsim.frame.Frame` (observation and truth) of the current frame."""
        return self._frame

    # --- Gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        sim_seed = options.pop("simulator_seed", None)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; known: simulator_seed")
        if sim_seed is None:
            sim_seed = int(self.np_random.integers(2**31))
        if int(sim_seed) != sim_seed or sim_seed < 0:
            raise ValueError(f"simulator_seed must be a non-negative integer, got {sim_seed!r}")
        sim_seed = int(sim_seed)
        if self._sim is None or sim_seed != self._sim_seed:  # same seed: the same (pure) simulator
            self._sim, self._sim_seed = self._make_simulator(sim_seed), sim_seed
        self._j = 0
        self._frame = self._sim.frame(0)
        self._done = False
        return self._observation(self._frame), self._frame_info(self._frame)

    def step(self, action):
        if self._frame is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        if self._done:
            raise gymnasium.error.ResetNeeded("the episode has ended (terminated): call reset()")
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (6,):
            raise ValueError(f"action must be 6 numbers [tx, ty, tz, rx, ry, rz], got shape {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action must be finite, got {action}")
        cur = self._frame
        if self._j == 0:
            reward, scored, T_gt, e_t, e_r = 0.0, False, None, None, None
        else:
            T_gt = inv_T(cur.truth.T_world_radar) @ self._prev_T_world_radar
            e_t, e_r = (float(e) for e in relative_pose_error(T_from_vec6(action), T_gt))
            reward, scored = -(e_t + self.rotation_weight * e_r), True
        if self._j + 1 < len(self._sim):
            self._prev_T_world_radar = cur.truth.T_world_radar.copy()
            self._j += 1
            self._frame = self._sim.frame(self._j)
            terminated = False
        else:
            terminated, self._done = True, True
        obs = self._observation(self._frame)
        info = self._frame_info(self._frame)
        info.update(scored=scored, T_cur_prev=T_gt, trans_error_m=e_t, rot_error_rad=e_r)
        return obs, float(reward), terminated, False, info

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; make the env with render_mode='rgb_array'")
            return None
        if self._frame is None:
            return np.zeros(self.render_size + (3,), np.uint8)
        return self.bev(self._frame)

    def bev(self, frame: Frame | None = None, **kwargs) -> np.ndarray:
        """The bird's-eye view of a frame (default: the current one) in its radar frame."""
        from .geometry import apply_T
        from .render import bev_image

        frame = self._frame if frame is None else frame
        radar = frame.observation.radar
        lidar = frame.observation.lidar
        lidar_xyz = None if lidar is None else apply_T(self._T_radar_lidar, lidar[:, :3])
        opts = dict(extent=self.render_extent, size=self.render_size)
        opts.update(kwargs)
        return bev_image(radar[:, :3], radar[:, 4], lidar_xyz=lidar_xyz, boxes=frame.observation.labels,
                         ego=self._ego_box, **opts)

    def close(self):
        self._sim = None
        self._frame = None
        self._done = True

    # --- building observations and infos ------------------------------------------------------
    def _pad(self, cloud: np.ndarray, n_max: int):
        n = len(cloud)
        if self.observation_mode == "sequence":
            return np.array(cloud, dtype=np.float32, copy=True).reshape(n, cloud.shape[1]), n
        out = np.zeros((n_max, cloud.shape[1]), np.float32)
        k = min(n, n_max)
        out[:k] = cloud[:k]
        return out, k

    def _observation(self, frame: Frame) -> dict:
        o = frame.observation
        radar, n = self._pad(o.radar, self.max_points)
        obs = {
            "radar": radar,
            "num_points": np.array(n, dtype=np.int64),
            "T_odom_camera": np.array(o.poses.T_odom_camera, dtype=np.float64, copy=True),
            "T_camera_radar": np.array(o.calib.T_camera_radar, dtype=np.float64, copy=True),
            "timestamp": np.array(o.timestamp, dtype=np.float64),
        }
        if self.lidar:
            lidar, m = self._pad(o.lidar, self.max_lidar_points)
            obs.update(lidar=lidar, num_lidar_points=np.array(m, dtype=np.int64),
                       T_camera_lidar=np.array(o.calib.T_camera_lidar, dtype=np.float64, copy=True))
        return obs

    def _frame_info(self, frame: Frame) -> dict:
        o = frame.observation
        dropped = 0 if self.observation_mode == "sequence" else max(len(o.radar) - self.max_points, 0)
        return {"frame_index": int(o.index), "sequence": int(o.sequence), "simulator_seed": self._sim_seed,
                "truth": _rebox(frame.truth, InfoTruth), "labels": _rebox(o.labels, InfoLabels),
                "radar_dropped": int(dropped)}


def to_observation(obs: dict, calib: Calibration | None = None, *, index: int = 0, sequence: int = 0) -> Observation:
    """A :class:`radsim.frame.Observation` from one (unbatched) environment observation.

    For plugging the ``accumulate`` estimators (which take Observations) into the environment
    loop: the radar (and lidar) trimmed to their counts, the odometry pose, the delivery time.
    ``calib`` supplies what the observation lacks (P2, and T_camera_lidar without lidar;
    pass ``env.unwrapped.calibration``); T_map_camera and T_utm_camera are set to T_odom_camera;
    labels are empty (the agent gets none).
    """
    n = int(obs["num_points"])
    radar = np.asarray(obs["radar"], np.float32)[:n].copy()
    lidar = None
    if "lidar" in obs:
        lidar = np.asarray(obs["lidar"], np.float32)[:int(obs["num_lidar_points"])].copy()
    if calib is None:
        from .sensors.rig import SensorRig

        calib = SensorRig().calibration
    T_cl = np.asarray(obs.get("T_camera_lidar", calib.T_camera_lidar), np.float64).copy()
    cal = Calibration(np.asarray(obs["T_camera_radar"], np.float64).copy(), T_cl, np.asarray(calib.P2).copy())
    T = np.asarray(obs["T_odom_camera"], np.float64)
    poses = Poses(T.copy(), T.copy(), T.copy())
    return Observation(sequence, index, float(obs["timestamp"]), radar, lidar, Labels.empty(), cal, poses)


__all__ = ["RadarEgoMotionEnv", "InfoTruth", "InfoLabels", "to_observation", "ROTATION_WEIGHT"]
