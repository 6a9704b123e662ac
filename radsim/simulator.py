"""The simulator: a scenario, a sensor rig and a clock, turned into a sequence of frames.

::

    from radsim import Simulator
    sim = Simulator("urban", seed=0)          # preset name or a Scenario; options as keywords
    len(sim); frame = sim.frame(7)            # random access == the 8th frame of iteration
    for frame in sim: ...

Each frame is generated alone from ``(seed, sequence, sensor, index)`` random streams, so random
access equals iteration, any frame can be regenerated alone, and memory does not grow with the
length of the sequence. One delivered frame (VoD timing):

* radar: the native scan nearest the 10 Hz delivery tick (``Clock``), cast at its exact capture
  time, turned into detections by the radar model; ``v_r_compensated`` uses the odometry's
  sensor velocity, as a real system would;
* lidar: one deskewed sweep at the lidar time;
* odometry poses at the pose time (delivery tick by default), with the odometry noise model;
* labels of the objects in the annotated area, boxed at the lidar time;
* the exact :class:`~radsim.frame.Truth` at the radar capture (and lidar) time.
"""
from __future__ import annotations

import math
from dataclasses import asdict, is_dataclass
from pathlib import Path

import numpy as np

from .frame import Frame, Observation, Truth
from .geometry import point_velocity
from .scenario import PRESETS, Scenario, ScenarioSpec
from .scenario.motion import MotionState
from .sensing import RadarRays, SceneSensor, radar_returns
from .sensors.labels import LABELS_SENSOR_CODE, LabelConfig, make_labels
from .sensors.lidar import LidarConfig, LidarModel
from .sensors.odometry import Odometry, OdometryConfig
from .sensors.rig import SensorRig
from .parallel import frames_in_workers
from .sensors.timing import Clock, NoRadarScanError, TimingConfig

LIDAR_SENSOR_CODE = 1
RADAR_SENSOR_CODE = 2
# Frames are simulated in blocks of this many: the ego and actor states at all the radar, lidar and
# pose instants of a block are evaluated in one vectorised call (the per-mover numpy calls cost about
# the same for 48 instants as for one). Element-wise these are the same numbers as one instant at a
# time, so a frame does not depend on the block it was computed in.
STATE_BLOCK = 16


def sensor_rng(seed: int, sequence: int, sensor: int, index: int) -> np.random.Generator:
    """The random stream of one (sequence, sensor, frame or scan): independent of every other."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sequence, sensor, index)))


def _config_dict(obj):
    if is_dataclass(obj):
        return {k: _config_dict(v) for k, v in asdict(obj).items()}
    if isinstance(obj, dict):
        return {k: _config_dict(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (tuple, list)):
        return [_config_dict(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj


class SimulatorSpec:
    """How to build a :class:`Simulator`: its arguments, picklable, so that another process (a
    worker of ``frames(workers=N)``, of ``radsim generate``, a Ray task on another machine) builds
    the same simulator with :meth:`make`::

        spec = SimulatorSpec("urban", seed=0, sequence=2, frames=300, lidar=False)
        sim = spec.make()                 # == Simulator("urban", seed=0, sequence=2, ...)
        sim.spec                          # the spec of a simulator, its scenario already built

    ``scenario`` is what ``Simulator`` takes first (a preset name, a ``ScenarioSpec``: what a spec
    file's ``[scenario]`` resolves into, or a built ``Scenario``); ``options`` its keyword
    arguments (a spec file's other tables resolve into them: ``radsim.specs.Spec.simulator_options``).
    ``sim.spec`` holds the built ``Scenario`` in place of a preset name, so that making it again
    (about 35 ms) skips building the scene (0.1-1 s).
    """

    def __init__(self, scenario: "str | ScenarioSpec | Scenario" = "urban", **options):
        self.scenario = scenario
        self.options = options

    def make(self) -> "Simulator":
        return Simulator(self.scenario, **self.options)

    def replace(self, **options) -> "SimulatorSpec":
        """The same spec with some keyword arguments changed."""
        return SimulatorSpec(self.scenario, **{**self.options, **options})

    def __eq__(self, other) -> bool:
        if not isinstance(other, SimulatorSpec):
            return NotImplemented
        same = (self.scenario is other.scenario or  # a built Scenario is equal only to itself
                not isinstance(self.scenario, Scenario) and self.scenario == other.scenario)
        return same and self.options == other.options

    def __repr__(self) -> str:
        scenario = self.scenario if isinstance(self.scenario, str) else f"<{type(self.scenario).__name__} {self.scenario.name}>"
        args = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        return f"SimulatorSpec({scenario!r}{', ' if args else ''}{args})"


class Simulator:
    """Frames of one simulated sequence.

    Args:
        scenario: a preset name (``"straight"``, ``"urban"``, ``"intersection"``, ``"campus"``,
            ``"old_town"``), a spec file (``"drive.toml"``, ``"drive.json"``), a spec dict (its
            tables: ``{"scenario": {...}, "radar": {...}}``), a ``ScenarioSpec`` or a built
            ``Scenario``. A spec gives every table; keywords given here replace (a dict: merge
            into) the spec's (``docs/specs.md``).
        seed: seeds the scenario (placements, actors) and every sensor's noise.
        sequence: index of this sequence in a dataset (splits the random streams).
        frames: number of delivered frames (default: the scenario's duration at 10 Hz). The scene
            does not depend on it: frame ``j`` is the same for any ``frames > j`` (up to the
            scenario's duration, 20 s for the presets; asking for more frames lengthens the
            scenario, which changes it).
        lidar: simulate the lidar (the slow part) or leave ``frame.lidar`` None (default True); a
            dict is the spec's ``[lidar]`` table (``enabled`` and ``LidarConfig`` fields).
        radar: radar preset name (``"vod"``, the default, ``"ideal"``), a dict of ``RadarConfig``
            fields (``{"preset": "vod", "az_fov_deg": 30}``), a ``RadarConfig`` or a ``RadarModel``.
        timing: ``TimingConfig`` or dict of its fields (13.33 Hz capture, 10 Hz delivery by default).
        odometry: ``"default"``, ``"none"`` (exact poses), a dict of fields or an ``OdometryConfig``.
        labels: ``LabelConfig`` or dict (label noise knobs, off by default).
        lidar_config: ``LidarConfig`` or dict (beams, azimuth step, noise).
        radar_rays: ``RadarRays`` or dict (the ray grid the radar returns come from; it covers the
            radar's field of view, ``RadarConfig.az_fov_deg`` / ``el_fov_deg``).
        raycaster: ``"embree"`` (default) or ``"pybullet"``.
        rig: a ``SensorRig`` or a dict: mountings ``{"radar": {"x": 3.6, "yaw_deg": 45}}`` (x, y, z
            in m, roll_deg, pitch_deg, yaw_deg in the ego frame) and/or ``SensorRig`` fields
            (VoD's extrinsics by default).
        **scenario_options: preset options (``duration``, ``actors``, ``pedestrians``, the
            preset's values such as ``speed_kmh`` for ``straight``, any ``[scenario]`` table).
    """

    def __init__(self, scenario="urban", seed: int = 0, sequence: int = 0,
                 frames: int | None = None, lidar=None, radar=None, timing=None, odometry=None,
                 labels=None, lidar_config=None, radar_rays=None, raycaster: str | None = None,
                 rig=None, **scenario_options):
        from .specs.spec import Spec, is_spec_path

        if int(seed) != seed or seed < 0 or int(sequence) != sequence or sequence < 0:
            raise ValueError(f"seed and sequence must be non-negative integers, got {seed!r}, {sequence!r}")
        if isinstance(scenario, Path):
            scenario = str(scenario)
        if is_spec_path(scenario) or isinstance(scenario, (dict, Spec)):
            # a spec: every table from it, the keywords given laid over it
            given = {k: v for k, v in dict(lidar=lidar, radar=radar, timing=timing, odometry=odometry, labels=labels,
                                            lidar_config=lidar_config, radar_rays=radar_rays, raycaster=raycaster,
                                            rig=rig).items() if v is not None}
            spec = scenario if isinstance(scenario, Spec) else Spec.load(scenario)
            spec = spec.with_options(**given, **scenario_options)
            scenario, scenario_options = spec.scenario, {}
            o = spec.simulator_options()
            lidar, radar, timing, odometry, labels = o["lidar"], o["radar"], o["timing"], o["odometry"], o["labels"]
            lidar_config, radar_rays, raycaster, rig = o["lidar_config"], o["radar_rays"], o["raycaster"], o["rig"]
        if isinstance(lidar, dict):  # a [lidar] table: enabled and LidarConfig fields
            if lidar_config is not None:
                raise ValueError("lidar: give the lidar's fields either as lidar={...} or as lidar_config, not both")
            lidar_config = {k: v for k, v in lidar.items() if k != "enabled"}
            lidar = lidar.get("enabled", True)
        lidar = True if lidar is None else lidar
        raycaster = "embree" if raycaster is None else raycaster
        # the arguments, as given, for self.spec (with the scenario itself once built, so that a
        # worker process making the simulator from the spec does not build the scene again)
        options = dict(seed=seed, sequence=sequence, frames=frames, lidar=lidar, radar=radar, timing=timing,
                       odometry=odometry, labels=labels, lidar_config=lidar_config, radar_rays=radar_rays,
                       raycaster=raycaster, rig=rig)
        self.seed, self.sequence = int(seed), int(sequence)
        _single_threaded_blas()
        self.timing = TimingConfig.coerce(timing, "timing")
        self.clock = Clock(self.timing, self.seed, self.sequence)
        if frames is not None and (int(frames) != frames or frames < 1):
            raise ValueError(f"frames must be a positive integer, got {frames!r}")
        self.scenario_spec = None  # the ScenarioSpec the scene was built from (None: given a Scenario)
        if isinstance(scenario, Scenario):
            if scenario_options:
                raise ValueError("scenario options only apply to a preset name or a spec, not to a Scenario object")
            self.scenario = scenario
        else:
            if frames is not None and "duration" not in scenario_options:
                # the scene must not depend on how many frames are asked for: keep the scenario's
                # own duration (20 s for the presets) and lengthen it only when more frames are wanted
                need = (frames - 1) / self.timing.lidar_rate_hz
                if need > _scenario_duration(scenario):
                    scenario_options["duration"] = need + 0.5
            self.scenario_spec = _scenario_spec(scenario, scenario_options)
            self.scenario = self.scenario_spec.build(self.seed, self.sequence)
        self.spec = SimulatorSpec(self.scenario, **options)
        n_max = int(math.floor(self.scenario.duration * self.timing.lidar_rate_hz + 1e-9)) + 1
        self.n_frames = n_max if frames is None else int(frames)
        if self.n_frames > n_max:
            raise ValueError(f"frames={frames} exceeds the scenario's {n_max} frames "
                             f"(duration {self.scenario.duration} s); pass a longer duration")
        self.rig = SensorRig.coerce(rig, "rig")
        self._T_ego_radar, self._T_ego_camera = self.rig.T_ego_radar, self.rig.T_ego_camera  # fixed from here on
        self.lidar_enabled = bool(lidar)
        self.lidar = LidarModel(LidarConfig.coerce(lidar_config, "lidar_config"))
        self.radar_rays = RadarRays.coerce(radar_rays, "radar_rays")
        self.radar_model = _radar_model(radar)
        rc = self.radar_model.config
        self._radar_dirs = self.radar_rays.directions(rc.az_fov_deg, rc.el_fov_deg)  # the radar's own FoV
        # no need to cast radar rays beyond the range the radar reports (returns there are cut)
        self._radar_cast_range = self.radar_rays.max_range_m
        if rc.has_fov_limits:
            self._radar_cast_range = min(self._radar_cast_range, rc.range_max_m)
        odo = OdometryConfig.coerce(odometry, "odometry")
        self.odometry = Odometry(odo, self.seed, self.sequence, self.n_frames, 1.0 / self.timing.lidar_rate_hz)
        self.label_config = LabelConfig.coerce(labels, "labels")
        self.label_config.validate()
        self.raycaster = raycaster
        self.sensor = SceneSensor(self.scenario, backend=raycaster)
        self._state_block = None  # index of the block of frames whose states are prefetched
        self._ego_states: dict[float, MotionState] = {}
        self.config = _config_dict({
            "scenario": self.scenario.name, "seed": self.seed, "sequence": self.sequence, "frames": self.n_frames,
            "duration": self.scenario.duration, "lidar": self.lidar_enabled, "timing": self.timing,
            "odometry": odo, "labels": self.label_config, "lidar_config": self.lidar.config,
            "radar_rays": self.radar_rays, "radar": self.radar_model.config.to_dict(),
            "raycaster": raycaster, "scenario_options": scenario_options,
            "rig": {"T_ego_lidar": self.rig.T_ego_lidar, "T_camera_lidar": self.rig.T_camera_lidar,
                    "T_camera_radar": self.rig.T_camera_radar, "P2": self.rig.P2},
        })

    @classmethod
    def from_spec(cls, spec, seed: int = 0, sequence: int = 0, frames: int | None = None, **options) -> "Simulator":
        """The simulator of a spec: a TOML or JSON file, a dict of its tables or a
        :class:`radsim.specs.Spec`; ``options`` (any keyword of :class:`Simulator`) are laid over
        it. Every problem of the spec is reported at once (:class:`radsim.specs.SpecError`)."""
        from .specs.spec import Spec

        if not isinstance(spec, Spec):
            spec = Spec.load(spec)
        return cls(spec, seed=seed, sequence=sequence, frames=frames, **options)

    def to_spec(self) -> dict:
        """The resolved spec of this simulator (every table, plain data): ``Simulator.from_spec(
        sim.to_spec(), seed=sim.seed, sequence=sim.sequence, frames=len(sim))`` gives the same frames."""
        from .specs.spec import Spec

        if self.scenario_spec is None:
            raise ValueError("this simulator was made from a Scenario object, which no spec describes")
        return Spec(self.scenario_spec, self.rig, self.radar_model.config, self.lidar_enabled, self.lidar.config,
                    self.timing, self.odometry.config, self.label_config, self.radar_rays, self.raycaster).to_dict()

    def __len__(self) -> int:
        return self.n_frames

    def __iter__(self):
        for j in range(self.n_frames):
            yield self.frame(j)

    def __getitem__(self, j: int) -> Frame:
        return self.frame(j)

    def frames(self, indices=None, workers: int = 1):
        """Frames ``indices`` (default: all), in that order.

        With ``workers > 1`` they are simulated in that many spawned worker processes, a block of
        ``STATE_BLOCK`` consecutive frames per task, and yielded in order: the same frames, byte
        for byte, as :meth:`frame` gives (a frame depends only on seed, sequence and index). Each
        worker makes its own copy of this simulator from :attr:`spec` (about half a second with
        the worker's start: worth it for hundreds of frames). See :mod:`radsim.parallel`.
        """
        indices = range(self.n_frames) if indices is None else list(indices)
        for j in indices:
            if int(j) != j or not 0 <= j < self.n_frames:
                raise IndexError(f"frame index {j!r} out of range 0..{self.n_frames - 1}")
        if int(workers) != workers or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        if workers == 1:
            for j in indices:
                yield self.frame(j)
            return
        yield from frames_in_workers(self, [int(j) for j in indices], int(workers), STATE_BLOCK)

    # --- one frame --------------------------------------------------------------------------
    def frame(self, j: int) -> Frame:
        """Delivered frame ``j`` (0-based), generated alone."""
        if int(j) != j or not 0 <= j < self.n_frames:
            raise IndexError(f"frame index {j!r} out of range 0..{self.n_frames - 1}")
        j = int(j)
        self._prefetch_states(j)
        radar, rtruth = self.radar_scan(j)
        lidar, ltruth = self.lidar_sweep(j) if self.lidar_enabled else (None, self._lidar_pose(j))
        calib = self.rig.calibration
        poses = self.poses(j)
        t_lidar, T_world_lidar = ltruth[0], ltruth[1]
        objects_l = self.scenario.object_states(t_lidar, self.sensor.actor_state(t_lidar))
        label_rng = sensor_rng(self.seed, self.sequence, LABELS_SENSOR_CODE, j) if self.label_config.noisy else None
        labels = make_labels(objects_l, T_world_lidar, calib.T_lidar_radar, calib.T_camera_lidar,
                             self.label_config, label_rng)
        obs = Observation(self.sequence, j, self.clock.delivery_time(j), radar, lidar, labels, calib,
                          poses, self.clock.radar_timestamp(j))
        truth = Truth(lidar_time=t_lidar, T_world_lidar=T_world_lidar,
                      lidar_instance=ltruth[2] if lidar is not None else np.zeros(0, np.int64),
                      lidar_point_time=ltruth[3] if lidar is not None else np.zeros(0), **rtruth)
        return Frame(obs, truth)

    def poses(self, j: int):
        """The odometry poses of frame ``j`` (``Poses``: what the pose file holds)."""
        return self.odometry.poses(j, self._ego(self.clock.pose_time(j)).T_world_body[0], self._T_ego_camera)

    def radar_and_poses(self, j: int):
        """Frame ``j``'s radar columns (N, 7) and odometry poses alone, without lidar, labels and
        truth: the same numbers as :meth:`frame` gives (what stacking earlier scans needs)."""
        self._prefetch_states(j)
        return self.radar_scan(j)[0], self.poses(j)

    def radar_scan(self, j: int):
        """Radar columns (N, 7) of frame ``j`` and its truth fields."""
        k = self.clock.radar_scan(j)
        t = self.clock.capture_time(k)
        ego = self._ego(t)
        T_world_ego = ego.T_world_body[0]
        T_world_radar = T_world_ego @ self._T_ego_radar
        v_radar_world = point_velocity(ego.velocity[0], ego.angular_velocity[0], T_world_ego[:3, 3],
                                       T_world_radar[:3, 3])  # omega x lever arm
        R = T_world_radar[:3, :3]
        v_radar = R.T @ v_radar_world
        w_radar = R.T @ ego.angular_velocity[0]
        ret = radar_returns(self.sensor, t, T_world_radar, v_radar_world, self.radar_rays, self._radar_dirs,
                            max_range=self._radar_cast_range)
        det = self.radar_model.detect(ret, sensor_rng(self.seed, self.sequence, RADAR_SENSOR_CODE, k),
                                      self.scenario.planes, T_world_radar, radar_velocity=v_radar,
                                      point_velocity=ret.velocity)
        xyz = det.xyz
        rng_ = np.linalg.norm(xyz, axis=1)
        u = np.divide(xyz, rng_[:, None], out=np.zeros_like(xyz), where=rng_[:, None] > 0)
        v_comp = det.v_r + u @ self.odometry.radar_velocity(j, v_radar)
        cols = np.column_stack([xyz, det.rcs_dbsm, det.v_r, v_comp, np.zeros(len(xyz))]).astype(np.float32)
        objects = self.scenario.object_states(t, self.sensor.actor_state(t))
        truth = dict(radar_capture_time=t, T_world_radar=T_world_radar, radar_velocity=v_radar,
                     radar_angular_velocity=w_radar, radar_instance=np.asarray(det.instance, np.int64),
                     radar_true_xyz=det.true_xyz, radar_body_xyz=det.body_xyz, objects=objects,
                     T_world_ego=T_world_ego)
        return cols, truth

    def _prefetch_states(self, j: int) -> None:
        """Evaluate the ego and actor states of frame ``j``'s block of frames (see STATE_BLOCK)."""
        block = j // STATE_BLOCK
        if block == self._state_block:
            return
        clock = self.clock
        times = []
        for i in range(block * STATE_BLOCK, min((block + 1) * STATE_BLOCK, self.n_frames)):
            try:
                times.append(clock.radar_capture_time(i))
            except NoRadarScanError:
                pass  # raised again, with its message, if frame i itself is asked for
            times += [clock.lidar_time(i), clock.pose_time(i)]
        times = list(dict.fromkeys(times))
        self.sensor.prefetch_actor_states(times)
        ego = self.scenario.ego.state(np.array(times))
        self._ego_states = {t: MotionState(ego.T_world_body[k:k + 1], ego.velocity[k:k + 1],
                                           ego.angular_velocity[k:k + 1], ego.speed[k:k + 1],
                                           ego.accel[k:k + 1], ego.station[k:k + 1])
                            for k, t in enumerate(times)}
        self._state_block = block

    def _ego(self, t: float) -> MotionState:
        """Exact ego state at ``t`` (prefetched for the instants of the current block)."""
        state = self._ego_states.get(t)
        return state if state is not None else self.scenario.ego.state(t)

    def _lidar_pose(self, j: int):
        t = self.clock.lidar_time(j)
        return t, self._ego(t).T_world_body[0] @ self.rig.T_ego_lidar

    def lidar_sweep(self, j: int):
        """Lidar columns (M, 4) of frame ``j`` and (time, T_world_lidar, instance, point times)."""
        t, T_world_lidar = self._lidar_pose(j)
        rng = sensor_rng(self.seed, self.sequence, LIDAR_SENSOR_CODE, j)
        if len(self.lidar.sector_offsets) == 1:
            points, inst = self._lidar_cast(t, T_world_lidar, slice(None), rng)
            return points, (t, T_world_lidar, inst, np.full(len(points), t))
        parts = []  # rolling sweep: one cast per azimuth sector at its own time (a loop over sectors)
        for k, dt in enumerate(self.lidar.sector_offsets):
            ts = t + dt
            T_k = self.scenario.ego.state(ts).T_world_body[0] @ self.rig.T_ego_lidar
            pts, inst = self._lidar_cast(ts, T_k, np.flatnonzero(self.lidar.ray_sector == k), rng)
            parts.append((pts, inst, np.full(len(pts), ts)))
        points, inst, times = (np.concatenate(x) for x in zip(*parts))
        return points, (t, T_world_lidar, inst, times)

    def _lidar_cast(self, t, T_world_lidar, rays, rng):
        """Points (lidar frame at ``t``) and instances of the rays ``rays`` fired at time ``t``."""
        R = T_world_lidar[:3, :3]
        dirs_world = self.lidar.directions[rays] @ R.T
        hits = self.sensor.cast(t, T_world_lidar[:3, 3], dirs_world, max_range=self.lidar.config.max_range_m,
                                kinematics=False)
        cos_inc = np.abs(np.einsum("ij,ij->i", hits.normal, hits.direction))
        ray_index = np.arange(len(self.lidar))[rays][hits.ray]
        points, valid = self.lidar.measure(ray_index, hits.distance, cos_inc, hits.material, rng)
        return points, self.scenario.instance_of_object[hits.object_index[valid]]


def _scenario_duration(scenario) -> float:
    """The default ``duration`` of a scenario preset or spec (0 for an unknown name: building it
    raises the clear error)."""
    if isinstance(scenario, ScenarioSpec):
        return scenario.duration
    preset = PRESETS.get(scenario) if isinstance(scenario, str) else None
    return 0.0 if preset is None else preset.duration


def _scenario_spec(scenario, options: dict) -> ScenarioSpec:
    """A preset name or a ScenarioSpec, with preset options, as a ScenarioSpec."""
    if isinstance(scenario, ScenarioSpec):
        return scenario.replace(**options) if options else scenario
    if isinstance(scenario, str):
        return ScenarioSpec.preset(scenario, **options)
    raise ValueError(f"scenario must be a preset name ({', '.join(PRESETS)}), a spec file (.toml, .json), a spec "
                     f"dict, a ScenarioSpec or a Scenario, got {type(scenario).__name__}")


def _single_threaded_blas():
    """Limit BLAS to one thread for this process.

    The simulator's matrix products are tiny (N x 3 by 3 x 3); with a multi-threaded OpenBLAS they
    stall behind Embree's worker threads on a 2-core machine (measured: 32 ms instead of 0.3 ms
    for a 65k x 3 product). One BLAS thread is never slower for these shapes. This is process-wide,
    so it is done once, on the first Simulator.
    """
    global _BLAS_LIMITED
    if not _BLAS_LIMITED:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=1, user_api="blas")
        _BLAS_LIMITED = True


_BLAS_LIMITED = False


def _radar_model(radar):
    """A RadarModel as is; a preset name, a dict of RadarConfig fields or a RadarConfig (ConfigError
    naming ``radar`` otherwise) made into one."""
    from .sensors.radar import RadarConfig, RadarModel

    if isinstance(radar, RadarModel):
        return radar
    return RadarModel(RadarConfig.coerce(radar, "radar"))


__all__ = ["Simulator", "SimulatorSpec", "sensor_rng"]
