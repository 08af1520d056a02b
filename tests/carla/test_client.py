"""CARLA client (issue 8, part 5): conversions and control mapping on synthetic sensor
data, and the client's tick loop against a small stand-in for the carla module (no
server can run here)."""

import math
import types

import numpy as np
import pytest

from semnav.carla.client import CarlaConfig, CarlaRunner
from semnav.carla.control import ControlMapConfig, to_vehicle_control
from semnav.carla.convert import (carla_lidar_to_scan, carla_location_to_enu, carla_to_ros_points, carla_yaw_to_enu,
                                  enu_yaw_to_carla, lidar_buffer_to_array)
from semnav.errors import SemnavError
from semnav.sensors.pc2scan import PointCloudToScanConfig
from semnav.maps.plan import Plan, PlanStep
from semnav.nav.method import Status
from semnav.sensors.scan import ScanSpec
from semnav.sim3d.lidar import LidarConfig

SPEC = ScanSpec()
CONV = PointCloudToScanConfig.for_spec(SPEC, min_height=-1.4, max_height=0.8)


def _raw(points_xyz: np.ndarray) -> bytes:
    """A CARLA raw_data buffer: float32 (x, y, z, intensity) per point."""
    pts = np.column_stack([points_xyz, np.full(len(points_xyz), 0.5)]).astype("<f4")
    return pts.tobytes()


def test_buffer_round_trip_and_errors():
    pts = np.random.default_rng(0).normal(size=(100, 3)).astype(np.float32)
    arr = lidar_buffer_to_array(_raw(pts))
    assert arr.shape == (100, 4) and arr.dtype == np.float32 and np.array_equal(arr[:, :3], pts)
    assert np.array_equal(lidar_buffer_to_array(memoryview(_raw(pts))), arr)
    with pytest.raises(SemnavError, match="16-byte"):
        lidar_buffer_to_array(_raw(pts)[:-4])


def test_left_handed_points_become_right_handed():
    """A wall 3 m to the car's right is at CARLA y = +3 (left-handed); in the scan it must
    be on the right: beam 27 (270 deg CCW from forward)."""
    ys = np.linspace(-20, 20, 400)
    zs = np.linspace(-1.0, 0.5, 4)
    wall = np.array([(x, 3.0, z) for x in ys for z in zs])
    assert carla_to_ros_points(wall)[:, 1].max() == pytest.approx(-3.0)
    scan = carla_lidar_to_scan(_raw(wall), SPEC, CONV)
    assert scan[27] == pytest.approx(3.0, abs=0.01)
    assert scan[9] == SPEC.range_max  # nothing on the left
    # the ground (2 m below the sensor) and a roof (5 m above) are outside the band
    ground = np.array([(x, y, -2.0) for x in range(-10, 11) for y in range(-10, 11)], float)
    assert np.all(carla_lidar_to_scan(_raw(ground), SPEC, CONV) == SPEC.range_max)


def test_carla_cloud_matches_the_simulators_scan():
    """A 3D simulator cloud written as CARLA would (y negated, float32 with intensity)
    gives the same scan as the simulator's own conversion."""
    pytest.importorskip("embreex", reason="needs the sim3d extra (embreex) to make a cloud")
    from semnav.sim3d.lidar import cloud_to_scan
    from semnav.sim3d.sim import Sim3D
    from worlds import straight_bridge

    sim = Sim3D(straight_bridge())
    step = sim.reset(-18.0, 1.0, 0.2)
    carla_points = step.cloud.points.copy()
    carla_points[:, 1] *= -1
    ours = cloud_to_scan(step.cloud, SPEC, sim.cfg.lidar)
    theirs = carla_lidar_to_scan(_raw(carla_points), SPEC, sim.cfg.lidar)
    assert np.allclose(ours, theirs, atol=1e-4)
    assert (ours < SPEC.range_max).sum() > 5


def test_pose_conversions():
    for yaw_c in (0.0, 30.0, 90.0, -135.0, 179.0):
        yaw = carla_yaw_to_enu(yaw_c)
        assert math.isclose(enu_yaw_to_carla(yaw) % 360, yaw_c % 360, abs_tol=1e-9)
        # moving forward in CARLA coordinates is moving along the ENU heading
        v = carla_location_to_enu(math.cos(math.radians(yaw_c)), math.sin(math.radians(yaw_c)), 0.0)
        assert np.allclose(v[:2], [math.cos(yaw), math.sin(yaw)])
    assert carla_yaw_to_enu(90.0) == pytest.approx(-math.pi / 2)  # CARLA +y is to the right: ENU south


def test_control_mapping():
    cfg = ControlMapConfig()
    left = to_vehicle_control(0.3, 0.0, 1.0, False, cfg)
    assert left.steer == pytest.approx(-0.3 / cfg.max_steer_angle)  # CARLA steers right for positive input
    assert to_vehicle_control(2.0, 0.0, 1.0, False, cfg).steer == -1.0  # clipped
    go = to_vehicle_control(0.0, 1.0, 0.0, False, cfg)
    assert go.throttle == pytest.approx(cfg.hold_throttle + 1.0 / cfg.accel_at_full_throttle) and go.brake == 0.0
    slow = to_vehicle_control(0.0, -4.0, 2.0, False, cfg)
    assert slow.throttle == 0.0 and slow.brake == pytest.approx(0.5)
    hold = to_vehicle_control(0.0, 0.0, 0.0, False, cfg)
    assert hold.brake == 1.0 and hold.throttle == 0.0
    back = to_vehicle_control(0.2, -1.0, -0.3, True, cfg)  # backing up faster: throttle in reverse gear
    assert back.reverse and back.throttle > 0 and back.brake == 0.0
    flip = to_vehicle_control(0.0, -1.0, 1.0, True, cfg)  # still rolling forward: brake before reversing
    assert flip.brake > 0 and flip.throttle == 0.0


def test_lidar_attributes_match_the_pattern():
    attrs = CarlaConfig().lidar_attributes()
    assert attrs["channels"] == "32" and attrs["rotation_frequency"] == "10"
    assert int(attrs["points_per_second"]) == 32 * 360 * 10
    assert float(attrs["lower_fov"]) == -30.67 and float(attrs["dropoff_general_rate"]) == 0.0
    with pytest.raises(SemnavError):
        CarlaConfig(lidar=LidarConfig(pattern="mid360")).lidar_attributes()


# --- a stand-in carla module ---------------------------------------------------------------

class _Vec:
    def __init__(self, x=0.0, y=0.0, z=0.0):
        self.x, self.y, self.z = float(x), float(y), float(z)


class _Rot:
    def __init__(self, pitch=0.0, yaw=0.0, roll=0.0):
        self.pitch, self.yaw, self.roll = pitch, yaw, roll


class _Transform:
    def __init__(self, location=None, rotation=None):
        self.location, self.rotation = location or _Vec(), rotation or _Rot()

    def get_forward_vector(self):
        y = math.radians(self.rotation.yaw)
        return _Vec(math.cos(y), math.sin(y), 0.0)


class _Control:
    def __init__(self, throttle=0.0, steer=0.0, brake=0.0, reverse=False, hand_brake=False):
        self.throttle, self.steer, self.brake = throttle, steer, brake
        self.reverse, self.hand_brake = reverse, hand_brake


class _Blueprint:
    def __init__(self, name):
        self.name, self.attributes = name, {}

    def set_attribute(self, key, value):
        assert isinstance(value, str)  # CARLA takes attribute values as strings
        self.attributes[key] = value


class _Vehicle:
    """Drives in CARLA's left-handed frame: yaw clockwise, steer > 0 turns right."""

    def __init__(self, where):
        self.tf = where
        self.speed = 0.0
        self.control = _Control()
        self.destroyed = False

    def get_transform(self):
        return self.tf

    def get_velocity(self):
        f = self.tf.get_forward_vector()
        return _Vec(f.x * self.speed, f.y * self.speed, 0.0)

    def get_control(self):
        return self.control

    def apply_control(self, c):
        self.control = c

    def get_physics_control(self):
        wheel = types.SimpleNamespace
        pos = [(125, -75), (125, 75), (-125, -75), (-125, 75)]  # cm: 2.5 m wheelbase
        return types.SimpleNamespace(wheels=[wheel(max_steer_angle=70.0, position=_Vec(x, y, 0)) for x, y in pos])

    def advance(self, dt):
        c = self.control
        sign = -1.0 if c.reverse else 1.0
        self.speed += (sign * 4.0 * c.throttle - math.copysign(8.0, self.speed) * c.brake * (self.speed != 0)) * dt
        angle = c.steer * math.radians(70.0)
        self.tf.rotation.yaw += math.degrees(self.speed / 2.5 * math.tan(angle) * dt)
        f = self.tf.get_forward_vector()
        self.tf.location.x += f.x * self.speed * dt
        self.tf.location.y += f.y * self.speed * dt

    def destroy(self):
        self.destroyed = True


class _Lidar:
    def __init__(self, parent, bp):
        self.parent, self.bp, self.callback, self.destroyed, self.stopped = parent, bp, None, False, False

    def listen(self, cb):
        self.callback = cb

    def stop(self):
        self.stopped = True

    def destroy(self):
        self.destroyed = True


class _World:
    def __init__(self):
        self.settings = types.SimpleNamespace(synchronous_mode=False, fixed_delta_seconds=None)
        self.frame = 100
        self.actors = []
        self.sync_seen = []

    def get_settings(self):
        return types.SimpleNamespace(**vars(self.settings))

    def apply_settings(self, s):
        self.settings = s

    def get_blueprint_library(self):
        return types.SimpleNamespace(find=_Blueprint)

    def get_map(self):
        return types.SimpleNamespace(get_spawn_points=lambda: [_Transform(_Vec(10, 5, 0.3), _Rot(yaw=0.0))])

    def spawn_actor(self, bp, where, attach_to=None):
        actor = _Lidar(attach_to, bp) if bp.name.startswith("sensor.") else _Vehicle(where)
        self.actors.append(actor)
        return actor

    def tick(self):
        self.sync_seen.append(self.settings.synchronous_mode)
        self.frame += 1
        vehicle = next(a for a in self.actors if isinstance(a, _Vehicle))
        lidar = next(a for a in self.actors if isinstance(a, _Lidar))
        vehicle.advance(self.settings.fixed_delta_seconds)
        # a wall 4 m to the car's left (CARLA y = -4 in the sensor frame)
        wall = np.array([(x, -4.0, z) for x in np.linspace(-10, 10, 200) for z in (-1.0, 0.0)])
        lidar.callback(types.SimpleNamespace(frame=self.frame, raw_data=_raw(wall)))
        return self.frame


def _fake_carla():
    world = _World()

    class Client:
        def __init__(self, host, port):
            self.address = (host, port)

        def set_timeout(self, t):
            pass

        def get_world(self):
            return world

        def load_world(self, town):
            return world

    mod = types.SimpleNamespace(Client=Client, Transform=_Transform, Location=_Vec, Rotation=_Rot,
                                VehicleControl=_Control)
    return mod, world


class _GoEast:
    """A method that asks for a velocity of 1.5 m/s east (ENU) for 60 steps, then is done."""

    name = "go-east"
    uses_true_pose = False

    def reset(self, overhead_map, plan, start_yaw):
        self.k, self.scans, self._status = 0, [], Status.RUNNING

    def act(self, obs):
        self.k += 1
        self.scans.append(obs.scan)
        if self.k >= 60:
            self._status = Status.DONE
        return (np.array([1.5, 0.0]) - obs.velocity) / 0.5

    @property
    def status(self):
        return self._status

    @property
    def info(self):
        return {"k": self.k}


def test_runner_drives_the_fake_server_and_cleans_up():
    mod, world = _fake_carla()
    method = _GoEast()
    plan = Plan([PlanStep("road", "open_space", 0.0)])
    log = CarlaRunner(method, CarlaConfig(), carla_module=mod).run(plan, max_steps=200)
    assert len(log) == 60 and log[-1]["status"] == "done"
    assert all(world.sync_seen) and world.settings.synchronous_mode is False  # restored afterwards
    assert log[-1]["x"] > 10 + 3.0 and abs(log[-1]["y"] + 5.0) < 0.5  # east in ENU; CARLA y=5 is ENU y=-5
    assert log[-1]["speed"] > 1.0
    assert all(a.destroyed for a in world.actors) and world.actors[1].stopped
    lidar_bp = world.actors[1].bp
    assert lidar_bp.attributes["points_per_second"] == str(32 * 360 * 10)
    assert method.scans[-1][9] == pytest.approx(4.0, abs=0.05)  # the wall is on the left
