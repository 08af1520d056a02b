"""Drive a CARLA ego vehicle with a semnav method (issue 8, part 5).

Each 10 Hz tick, in CARLA's synchronous mode:

1. the LiDAR measurement of this frame is converted to a ScanSpec scan
   (`semnav.carla.convert.carla_lidar_to_scan`: left-handed -> REP-103, then
   pointcloud_to_laserscan semantics with the height band of `LidarConfig`);
2. the ego's transform and velocity are converted to ENU (yaw, velocity; the true pose
   only for a method that declares `uses_true_pose`);
3. the method (the semantic navigator, or the waypoint baseline) returns a world-frame
   acceleration; `TrackingController` turns it into a wheel angle and a longitudinal
   acceleration, exactly as in semnav's own 3D simulator;
4. `to_vehicle_control` maps those to throttle, steer, brake and gear, applied as a
   `carla.VehicleControl`.

The `carla` package is imported on connect (pass `carla_module` to use another object
with the same API, as the tests do). Written for CARLA 0.9.15 and 0.9.16; see
docs/CARLA.md for how to run it against a server.
"""

from __future__ import annotations

import math
import queue
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from semnav.errors import SemnavError
from semnav.maps.overhead import OverheadMap
from semnav.maps.plan import Plan
from semnav.nav.method import Method, Observation, Status
from semnav.sensors.scan import ScanSpec
from semnav.carla.control import ControlCommand, ControlMapConfig, to_vehicle_control
from semnav.carla.convert import carla_lidar_to_scan, carla_location_to_enu, carla_yaw_to_enu
from semnav.sim3d.lidar import LidarConfig
from semnav.sim.car import CarConfig, CarState, ControllerConfig, TrackingController


@dataclass(frozen=True)
class CarlaConfig:
    """Connection, ego vehicle, LiDAR and control settings."""

    host: str = "localhost"  # CARLA server host
    port: int = 2000  # CARLA server RPC port
    timeout: float = 20.0  # s to wait for the server
    town: str | None = None  # map to load (e.g. "Town03"); None keeps the loaded one
    vehicle: str = "vehicle.mini.cooper_s_2021"  # ego blueprint (a small car, wheelbase about 2.5 m)
    spawn_index: int = 0  # which of the map's spawn points
    spawn: tuple[float, float, float, float] | None = None  # (x, y, z m, yaw deg), CARLA frame; beats spawn_index
    dt: float = 0.1  # s, synchronous fixed_delta_seconds (10 Hz: the LiDAR's rotation rate)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    lidar_dropoff: float = 0.0  # CARLA's dropoff_general_rate (its default 0.45 drops points at random)
    spec: ScanSpec = field(default_factory=ScanSpec)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    control: ControlMapConfig = field(default_factory=ControlMapConfig)
    speed_max: float = 2.5  # m/s, as the 3D simulator's car
    max_steer: float = math.radians(35.0)  # rad, the controller's wheel angle limit (below the car's)
    sensor_timeout: float = 5.0  # s to wait for a tick's LiDAR measurement

    def lidar_attributes(self) -> dict[str, str]:
        """Blueprint attributes of sensor.lidar.ray_cast matching `lidar` (spinning pattern)."""
        lc = self.lidar
        if lc.pattern != "spinning32":
            raise SemnavError("CARLA's ray_cast LiDAR is a spinning LiDAR: use LidarConfig(pattern='spinning32')")
        rate = 1.0 / self.dt
        per_rev = lc.channels * int(round(360.0 / lc.h_resolution))
        return {"channels": str(lc.channels), "range": str(lc.max_range), "rotation_frequency": f"{rate:g}",
                "points_per_second": str(int(per_rev * rate)), "upper_fov": str(lc.elevation[1]),
                "lower_fov": str(lc.elevation[0]), "dropoff_general_rate": str(self.lidar_dropoff),
                "dropoff_intensity_limit": "1.0", "dropoff_zero_intensity": "0.0",
                "noise_stddev": str(lc.range_noise)}

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class EgoState:
    """The ego vehicle in ENU: position (m), yaw (rad), velocity (m/s), signed speed, wheel angle."""

    position: np.ndarray
    yaw: float
    velocity: np.ndarray
    speed: float
    steer: float


def ego_state(actor, max_steer_angle: float) -> EgoState:
    """Read a CARLA vehicle actor into ENU."""
    tf = actor.get_transform()
    v = actor.get_velocity()
    f = tf.get_forward_vector()
    speed = v.x * f.x + v.y * f.y + v.z * f.z
    steer = -float(actor.get_control().steer) * max_steer_angle
    return EgoState(carla_location_to_enu(tf.location.x, tf.location.y, tf.location.z),
                    carla_yaw_to_enu(tf.rotation.yaw), carla_location_to_enu(v.x, v.y, v.z)[:2], float(speed), steer)


def control_step(method: Method, controller: TrackingController, scan: np.ndarray, ego: EgoState, t: float,
                 control: ControlMapConfig) -> tuple[ControlCommand, np.ndarray]:
    """One tick's decision: (the CARLA command, the method's acceleration)."""
    pose = np.array([ego.position[0], ego.position[1], ego.yaw]) if method.uses_true_pose else None
    accel = np.asarray(method.act(Observation(scan, ego.velocity.copy(), ego.yaw, t, pose)), float)
    state = CarState(float(ego.position[0]), float(ego.position[1]), ego.yaw, ego.speed, ego.steer)
    if method.status is not Status.RUNNING:
        steer, a = controller.track(np.zeros(2), state)  # stop where it is
    else:
        steer, a = controller.command(accel, state)
    return to_vehicle_control(steer, a, ego.speed, controller.reversing, control), accel


def _wheelbase(physics) -> float | None:
    """m between front and rear axles from a CARLA VehiclePhysicsControl (wheel positions in cm)."""
    wheels = list(getattr(physics, "wheels", []) or [])
    if len(wheels) < 4:
        return None
    p = np.array([[w.position.x, w.position.y, w.position.z] for w in wheels]) / 100.0
    return float(np.linalg.norm((p[0] + p[1]) / 2 - (p[2] + p[3]) / 2))


class CarlaRunner:
    """Connects to a CARLA server, spawns the ego and its LiDAR, and drives missions."""

    def __init__(self, method: Method, cfg: CarlaConfig = CarlaConfig(), carla_module=None) -> None:
        self.method = method
        self.cfg = cfg
        self._carla = carla_module
        self.actors: list = []

    def _module(self):
        if self._carla is None:
            try:
                import carla
            except ImportError as e:
                raise SemnavError("the CARLA client needs the CARLA Python API matching your server: "
                                  "pip install 'semnav[carla]' (carla==0.9.16) or the wheel shipped with "
                                  "your CARLA build; see docs/CARLA.md") from e
            self._carla = carla
        return self._carla

    def run(self, plan: Plan, overhead_map: OverheadMap | None = None, max_steps: int = 3000,
            on_step=None) -> list[dict]:
        """Drive until the method reports done or failed, or `max_steps` ticks; returns one
        log row per tick. `on_step(row)` is called after each tick (for live display)."""
        carla = self._module()
        cfg = self.cfg
        try:
            client = carla.Client(cfg.host, cfg.port)
            client.set_timeout(cfg.timeout)
            world = client.load_world(cfg.town) if cfg.town else client.get_world()
        except RuntimeError as e:
            raise SemnavError(f"cannot reach a CARLA server at {cfg.host}:{cfg.port} ({e}); start CarlaUE4.sh "
                              f"first, or pass --host/--port") from e
        original = world.get_settings()
        log: list[dict] = []
        try:
            settings = world.get_settings()
            settings.synchronous_mode = True
            settings.fixed_delta_seconds = cfg.dt
            world.apply_settings(settings)
            ego, lidar, measurements = self._spawn(carla, world)
            physics = ego.get_physics_control()
            wheels = list(getattr(physics, "wheels", []) or [])
            max_wheel = math.radians(wheels[0].max_steer_angle) if wheels else cfg.control.max_steer_angle
            control_cfg = replace(cfg.control, max_steer_angle=max_wheel)
            wheelbase = _wheelbase(physics) or CarConfig().wheelbase
            car = CarConfig(wheelbase=wheelbase, length=max(3.8, wheelbase), max_steer=min(cfg.max_steer, max_wheel),
                            speed_max=cfg.speed_max, dt=cfg.dt)
            controller = TrackingController(car, cfg.controller)
            conversion = cfg.lidar  # the 3D simulator's cloud -> scan conversion (carla_lidar_to_scan)
            world.tick()
            first = ego_state(ego, max_wheel)
            self.method.reset(overhead_map, plan, first.yaw)
            for k in range(max_steps):
                frame = world.tick()
                meas = measurements.get(timeout=cfg.sensor_timeout)
                while meas.frame < frame:  # drop measurements of earlier ticks
                    meas = measurements.get(timeout=cfg.sensor_timeout)
                scan = carla_lidar_to_scan(meas.raw_data, cfg.spec, conversion)
                ego_now = ego_state(ego, max_wheel)
                command, accel = control_step(self.method, controller, scan, ego_now, k * cfg.dt, control_cfg)
                ego.apply_control(carla.VehicleControl(throttle=command.throttle, steer=command.steer,
                                                       brake=command.brake, reverse=command.reverse,
                                                       hand_brake=command.hand_brake))
                row = {"t": round(k * cfg.dt, 2), "frame": int(frame), "x": float(ego_now.position[0]),
                       "y": float(ego_now.position[1]), "yaw": ego_now.yaw, "speed": ego_now.speed,
                       "accel": accel.tolist(), "command": asdict(command), "status": self.method.status.value,
                       "info": dict(self.method.info)}
                log.append(row)
                if on_step is not None:
                    on_step(row)
                if self.method.status is not Status.RUNNING:
                    break
        except queue.Empty as e:
            raise SemnavError(f"no LiDAR data from CARLA within {cfg.sensor_timeout} s of a tick") from e
        finally:
            self.close()
            world.apply_settings(original)
        return log

    def _spawn(self, carla, world):
        cfg = self.cfg
        library = world.get_blueprint_library()
        ego_bp = library.find(cfg.vehicle)
        if cfg.spawn is not None:
            x, y, z, yaw = cfg.spawn
            where = carla.Transform(carla.Location(x=x, y=y, z=z), carla.Rotation(yaw=yaw))
        else:
            points = world.get_map().get_spawn_points()
            if not 0 <= cfg.spawn_index < len(points):
                raise SemnavError(f"spawn index {cfg.spawn_index} is outside the map's {len(points)} spawn points")
            where = points[cfg.spawn_index]
        ego = world.spawn_actor(ego_bp, where)
        self.actors.append(ego)
        lidar_bp = library.find("sensor.lidar.ray_cast")
        for key, value in cfg.lidar_attributes().items():
            lidar_bp.set_attribute(key, value)
        mount = carla.Transform(carla.Location(x=0.0, z=cfg.lidar.mount_height))
        lidar = world.spawn_actor(lidar_bp, mount, attach_to=ego)
        self.actors.append(lidar)
        measurements: queue.Queue = queue.Queue()
        lidar.listen(measurements.put)
        return ego, lidar, measurements

    def close(self) -> None:
        """Stop the sensor and destroy every actor this runner spawned (sensor first)."""
        for actor in reversed(self.actors):
            if hasattr(actor, "stop"):
                actor.stop()
            actor.destroy()
        self.actors = []
