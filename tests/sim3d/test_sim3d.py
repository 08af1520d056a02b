"""3D scenes, LiDAR, car and collisions (issue 8): analytic answers, references, invariants."""

import math

import numpy as np
import pytest
import shapely
import shapely.affinity

from semnav.errors import ConfigError
from semnav.sensors.pc2scan import PointCloudToScanConfig, pointcloud_to_scan
from semnav.sensors.cloud import height_above_ground
from semnav.sensors.raycast import RayCaster
from semnav.sensors.scan import ScanSpec
from semnav.sim3d.collision import CollisionChecker, box_triangle_overlap, reference_box_triangle_overlap
from semnav.sim3d.lidar import (AGENT_KIND, BruteForceCaster, LidarConfig, cast_cylinders, cloud_to_scan,
                                directions)
from semnav.sim3d.scene import FACE_KIND_ID, Heightfield, build_scene, crop_scene
from semnav.sim.car import CarConfig, CarState, TrackingController, step_bicycle
from semnav.sim3d.chassis import chassis_frame, chassis_frames
from semnav.world.towns import make_town
from worlds import building_field, cross_intersection, straight_bridge

embreex = pytest.importorskip("embreex", reason="3D LiDAR ray casting needs the sim3d extra (embreex)")

from semnav.sim3d.lidar import EmbreeCaster, Lidar3D  # noqa: E402
from semnav.sim3d.sim import Sim3D, Sim3DConfig  # noqa: E402


def _flat_rotation(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def bridge_scene():
    return build_scene(straight_bridge())


@pytest.fixture(scope="module")
def building_scene():
    return build_scene(building_field())


# --- scene -------------------------------------------------------------------------------------

def test_heightfield_is_exact_on_a_plane():
    hf = Heightfield(-10.0, -5.0, 2.0, np.zeros((8, 12)))
    nodes = hf.nodes()
    hf.z = (0.3 * nodes[:, 0] - 0.2 * nodes[:, 1] + 1.0).reshape(8, 12)
    pts = np.random.default_rng(0).uniform([-10, -5], [12, 9], size=(200, 2))
    assert np.allclose(hf.height(pts), 0.3 * pts[:, 0] - 0.2 * pts[:, 1] + 1.0)


def test_flat_scene_heights(building_scene):
    s = building_scene
    assert np.allclose(s.ground.height(np.array([[20.0, 0.0], [60.0, 30.0]])), 0.0)
    building = s.vertices[s.faces[s.face_kind == FACE_KIND_ID["building"]]]
    assert 6.0 <= building[..., 2].max() <= 20.0
    fence = s.vertices[s.faces[s.face_kind == FACE_KIND_ID["fence"]]]
    assert np.isclose(fence[..., 2].max(), 1.2, atol=1e-5)
    assert np.isclose(fence[..., 2].min(), -0.3, atol=1e-5)  # embedded below the ground


def test_bridge_deck_over_water(bridge_scene):
    s = bridge_scene
    assert len(s.decks) == 1
    ((_, level),) = s.waters
    assert s.surface_height(np.array([[0.0, 0.0]]))[0] == pytest.approx(0.0)  # level deck at road height
    assert level == pytest.approx(-1.5)
    assert s.ground.height(np.array([[0.0, 0.0]]))[0] < level  # the channel bed runs under the deck
    rail = s.vertices[s.faces[s.face_kind == FACE_KIND_ID["railing"]]]
    assert np.isclose(rail[..., 2].max(), 1.0, atol=1e-5)  # 1 m above the deck, not the water


def test_scene_is_seeded_and_rural_is_deformed():
    a, b = build_scene(make_town("rural", 0)), build_scene(make_town("rural", 0))
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.face_kind, b.face_kind)
    assert a.ground.z.std() > 0.3  # slopes and bumps
    assert any(abs(d.z_end - d.z_start) > 0.05 or d.camber > 0 for d in a.decks)  # a bridge that is not level
    flat = build_scene(make_town("suburban", 0))
    assert all(d.z_start == d.z_end == 0.0 and d.camber == 0.0 for d in flat.decks)
    road = np.asarray(flat.world.routes[0].interpolate(0.5, normalized=True).coords)
    assert flat.ground.height(road)[0] == 0.0


# --- LiDAR -------------------------------------------------------------------------------------

def test_patterns():
    spin = directions(LidarConfig())
    assert spin.shape == (32 * 360, 3) and np.allclose(np.linalg.norm(spin, axis=1), 1.0)
    el = np.degrees(np.arcsin(spin[:, 2]))
    assert len(np.unique(el.round(6))) == 32 and el.min() == pytest.approx(-30.67) and el.max() == pytest.approx(10.67)
    cfg = LidarConfig(pattern="mid360", mid360_points=5000)
    f0, f1 = directions(cfg, 0), directions(cfg, 1)
    assert f0.shape == (5000, 3) and not np.allclose(f0, f1)  # non-repetitive
    el = np.degrees(np.arcsin(np.concatenate([f0, f1])[:, 2]))
    assert el.min() >= -7.0 - 1e-9 and el.max() <= 52.0 + 1e-9
    # two frames together cover the field of view more finely than one: nearest-neighbour gap shrinks
    rng = np.random.default_rng(0)
    az, z = rng.uniform(0, 2 * np.pi, 300), rng.uniform(np.sin(np.radians(-7)), np.sin(np.radians(52)), 300)
    probe = np.column_stack([np.sqrt(1 - z * z) * np.cos(az), np.sqrt(1 - z * z) * np.sin(az), z])
    gap = [np.min(np.linalg.norm(probe[:, None] - f[None], axis=2), axis=1).mean() for f in (f0, np.vstack([f0, f1]))]
    assert gap[1] < gap[0]


def test_embree_matches_bruteforce(building_scene):
    small = crop_scene(building_scene, np.array([75.0, 4.0]), 15.0)
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(3000, 3))
    dirs[:, 2] = -np.abs(dirs[:, 2]) * 0.5
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    origins = np.tile([75.0, 4.0, 1.7], (len(dirs), 1))
    t_e, f_e = EmbreeCaster(small).cast(origins, dirs)
    t_b, f_b = BruteForceCaster(small).cast(origins, dirs)
    assert np.array_equal(np.isfinite(t_e), np.isfinite(t_b))
    both = np.isfinite(t_b)
    assert both.mean() > 0.5
    assert np.abs(t_e[both] - t_b[both]).max() < 1e-3


def test_rays_hit_ground_and_wall_at_known_distances(building_scene):
    caster = EmbreeCaster(building_scene)
    o = np.array([[20.0, 0.0, 1.7], [60.0, 0.0, 1.7]])
    d = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])  # down to the ground; east to the building's west face
    t, face = caster.cast(o, d)
    assert t == pytest.approx([1.7, 20.0], abs=1e-4)
    assert building_scene.face_kind[face].tolist() == [FACE_KIND_ID["ground"], FACE_KIND_ID["building"]]


def test_cylinders_analytic():
    cyl = np.array([[5.0, 0.0, 0.5, 0.0, 1.75]])
    dirs = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    t = cast_cylinders(np.array([0.0, 0.0, 1.0]), dirs, cyl)
    assert t[0] == pytest.approx(4.5) and np.isinf(t[1])
    # straight down onto the top from 3 m: hits the top disk at z = 1.75
    assert cast_cylinders(np.array([5.2, 0.1, 3.0]), dirs[2:], cyl)[0] == pytest.approx(1.25)


# Not (-20, 1) before the bridge: the 2 m heightfield dips 0.4-1.5 m into a ditch in front
# of the deck's end there, and the ground-relative band rightly reads the deck's edge above it.
@pytest.mark.parametrize("world_fn,pose", [(cross_intersection, (3.0, 2.0, 0.3)),
                                           (straight_bridge, (-35.0, 1.0, 0.0)),
                                           (straight_bridge, (5.0, 0.5, 0.1))])
@pytest.mark.parametrize("beam_width", [2.0, None])
def test_scan_from_cloud_matches_fine_2d_raycast(world_fn, pose, beam_width):
    """On flat ground every obstacle crosses the height band, so the 3D pipeline must give
    the planar answer: the 2D ray caster at the LiDAR's azimuths, binned the same way (each
    beam's 2 deg window, or its whole bin)."""
    world = world_fn()
    cfg = LidarConfig(range_noise=0.0, h_resolution=0.2, beam_width=beam_width)
    lidar = Lidar3D(build_scene(world), cfg)
    spec = ScanSpec()
    x, y, yaw = pose
    scan3d = cloud_to_scan(lidar.capture(np.array([x, y, cfg.mount_height]), _flat_rotation(yaw)), spec, cfg)
    fine = ScanSpec(n_beams=1800, range_max=40.0, angle_min=math.radians(0.1))  # the LiDAR's azimuths
    r = RayCaster(world.segments, fine, bounds=world.bounds).scan(np.array([[x, y]]), np.array([yaw]))[0]
    pts = np.column_stack([r * np.cos(fine.angles), r * np.sin(fine.angles), np.zeros(1800)])[r < 40.0]
    k = cfg.beam_stride(spec)
    assert k == (5 if beam_width else 1)
    windows = ScanSpec(n_beams=36 * k)
    ref = pointcloud_to_scan(pts, windows, PointCloudToScanConfig.for_spec(windows, min_height=-1.0, max_height=1.0))
    assert np.abs(scan3d - ref[::k]).max() < 0.1


@pytest.mark.parametrize("world_fn,pose", [(cross_intersection, (3.0, 2.0, 0.3)), (building_field, (20.0, 8.0, 0.4))])
def test_beams_read_like_the_2d_rays(world_fn, pose):
    """The 2D-trained perception reads single-ray beams: a beam's 2 deg window gives the 2D
    ray's range to within a few decimetres, where its whole 10 deg bin reads walls met at
    an angle metres nearer."""
    world = world_fn()
    spec = ScanSpec()
    x, y, yaw = pose
    ray = RayCaster(world.segments, spec, bounds=world.bounds).scan(np.array([[x, y]]), np.array([yaw]))[0]
    scene = build_scene(world)
    err = {}
    for width in (2.0, None):
        cfg = LidarConfig(range_noise=0.0, beam_width=width)
        cloud = Lidar3D(scene, cfg).capture(np.array([x, y, cfg.mount_height]), _flat_rotation(yaw))
        err[width] = np.abs(cloud_to_scan(cloud, spec, cfg) - ray)
    assert np.median(err[2.0]) < 0.1 and err[2.0].max() < 1.0
    assert err[None].max() > 2.0


def test_band_drops_ground_and_water(bridge_scene):
    """On flat ground the band keeps no ground or water return within the scan's range, only
    what stands on it."""
    cfg = LidarConfig(range_noise=0.0)
    lidar = Lidar3D(bridge_scene, cfg)
    spec = ScanSpec()
    conv = cfg.scan_conversion(spec)
    for x in (-45.0, 0.0):  # on the road; on the deck, over the water
        cloud = lidar.capture(np.array([x, 0.0, 1.7]), np.eye(3))
        h = height_above_ground(cloud.points, conv.ground)
        planar = np.hypot(cloud.points[:, 0], cloud.points[:, 1])
        in_band = (h >= conv.min_height) & (h <= conv.max_height) & (planar <= spec.range_max)
        assert (cloud.kinds == FACE_KIND_ID["ground"]).sum() > 1000
        surfaces = np.isin(cloud.kinds, [FACE_KIND_ID["ground"], FACE_KIND_ID["water"], FACE_KIND_ID["deck"]])
        assert in_band.any() and not (in_band & surfaces).any()
    cloud = lidar.capture(np.array([-45.0, 0.0, 1.7]), np.eye(3))
    assert cloud_to_scan(cloud, spec, cfg)[0] == spec.range_max
    person = np.array([[-40.0, 0.0, 0.3, 0.0, 1.75]])
    cloud = lidar.capture(np.array([-45.0, 0.0, 1.7]), np.eye(3), person)
    assert (cloud.kinds == AGENT_KIND).any()
    assert cloud_to_scan(cloud, spec, cfg)[0] == pytest.approx(4.7, abs=0.05)


# --- car -------------------------------------------------------------------------------------

def test_bicycle_limits_and_turn_radius():
    car = CarConfig()
    s = CarState(0.0, 0.0, 0.0)
    speeds = []
    for _ in range(30):
        s = step_bicycle(s, 0.0, 10.0, car)
        speeds.append(s.speed)
    assert np.allclose(np.diff(speeds)[:5], car.accel_max * car.dt)
    assert max(speeds) == pytest.approx(car.speed_max)
    # steering reaches full lock no faster than the rate limit, then circles at min_turn_radius
    s = CarState(0.0, 0.0, 0.0, speed=1.0)
    s1 = step_bicycle(s, 1.0, 0.0, car)
    assert s1.steer == pytest.approx(car.steer_rate * car.dt)
    pts = []
    for _ in range(400):
        s = step_bicycle(s, 1.0, 0.0, car)
        pts.append((s.x, s.y))
    pts = np.array(pts[100:])
    centre = (pts.max(axis=0) + pts.min(axis=0)) / 2
    assert np.linalg.norm(pts - centre, axis=1) == pytest.approx(car.min_turn_radius, abs=0.05)
    assert car.min_turn_radius == pytest.approx(1.25 / math.sin(math.atan(0.5 * math.tan(math.radians(35)))))


@pytest.mark.parametrize("angle", [90.0, -60.0, 170.0])
def test_controller_follows_commanded_direction(angle):
    """Accelerations that a double integrator would turn into a velocity along `angle`
    end with the car moving that way, including a K-turn for a direction behind it."""
    car = CarConfig()
    ctrl = TrackingController(car)
    s = CarState(0.0, 0.0, 0.0)
    want = 1.5 * np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle))])
    for _ in range(300):
        accel = (want - s.velocity(car)) / 0.5  # a velocity-tracking policy
        steer, a = ctrl.command(accel, s)
        s = step_bicycle(s, steer, a, car)
        assert abs(s.steer) <= car.max_steer + 1e-12 and -car.reverse_max - 1e-9 <= s.speed <= car.speed_max + 1e-9
    assert np.allclose(s.velocity(car), want, atol=0.1)


def test_chassis_follows_a_slope():
    car = CarConfig()
    frame_o, rot = chassis_frame(CarState(10.0, 3.0, 0.0), car, lambda xy: 0.1 * xy[:, 0])
    assert np.allclose(rot.T @ rot, np.eye(3))
    assert rot[2, 0] == pytest.approx(0.1 / math.sqrt(1.01))  # nose up the slope
    assert abs(rot[2, 1]) < 1e-12 and frame_o[2] == pytest.approx(1.0)


def test_chassis_frames_lie_in_a_tilted_plane_at_any_yaw():
    # On the plane z = a x + b y every car's up axis is the plane's normal whatever its yaw,
    # its forward axis is its heading lifted into the plane, and its origin is on the plane.
    car, a, b = CarConfig(), 0.08, -0.15
    yaws = np.linspace(-np.pi, np.pi, 9)
    states = [CarState(3.0 * k, -2.0 * k, float(yaw)) for k, yaw in enumerate(yaws)]
    origins, rots = chassis_frames(states, car, lambda xy: a * xy[:, 0] + b * xy[:, 1])
    normal = np.array([-a, -b, 1.0]) / math.sqrt(1 + a * a + b * b)
    for st, o, rot in zip(states, origins, rots):
        assert np.allclose(rot.T @ rot, np.eye(3)) and np.linalg.det(rot) == pytest.approx(1.0)
        assert np.allclose(rot[:, 2], normal)
        heading = np.array([math.cos(st.yaw), math.sin(st.yaw)])
        assert np.allclose(rot[:2, 0] / np.linalg.norm(rot[:2, 0]), heading)
        assert o[2] == pytest.approx(a * st.x + b * st.y)
    one_o, one_rot = chassis_frame(states[3], car, lambda xy: a * xy[:, 0] + b * xy[:, 1])
    assert np.array_equal(one_o, origins[3]) and np.array_equal(one_rot, rots[3])


# --- collisions ------------------------------------------------------------------------------

def test_box_triangle_overlap_known_cases():
    c, axes, half = np.zeros(3), np.eye(3), np.array([2.0, 1.0, 0.5])
    tris = np.array([
        [[0.1, 0.1, 0.1], [0.2, 0.1, 0.1], [0.1, 0.2, 0.1]],  # inside
        [[5, 5, 5], [6, 5, 5], [5, 6, 5]],  # far away
        [[-10, -10, 0.0], [10, -10, 0.0], [0, 10, 0.0]],  # a big plane through the box, corners outside
        [[-10, -10, 0.6], [10, -10, 0.6], [0, 10, 0.6]],  # the same plane just above it
        [[1.5, 0.0, 0.0], [5, 0, 0], [5, 1, 0]],  # one corner inside
        [[2.5, -3, 0], [3.5, 3, 0], [2.5, 3, 0]],  # beside it, not touching
    ])
    assert box_triangle_overlap(c, axes, half, tris).tolist() == [True, False, True, False, True, False]


def test_box_triangle_overlap_agrees_with_sampling_reference():
    rng = np.random.default_rng(1)
    disagree = 0
    for _ in range(300):
        yaw = rng.uniform(-np.pi, np.pi)
        axes = _flat_rotation(yaw)
        half = rng.uniform(0.3, 2.0, 3)
        tri = rng.uniform(-3, 3, (1, 3, 3))
        fast = bool(box_triangle_overlap(np.zeros(3), axes, half, tri)[0])
        ref = reference_box_triangle_overlap(np.zeros(3), axes, half, tri[0])
        assert fast or not ref  # no overlap the sampling finds may be missed
        disagree += fast != ref
    assert disagree <= 6  # only grazing contacts thinner than the sampling step


def test_collision_checker(building_scene, bridge_scene):
    car = CarConfig()
    chk = CollisionChecker(building_scene, car)
    assert chk.obstacle_hits(CarState(20.0, 0.0, 0.0)).size == 0
    # building west face at x = 80: the car's nose (centre + 1.9 m) reaches it between 77.9 and 78.3
    assert chk.obstacle_hits(CarState(77.9, 0.0, 0.0)).size == 0
    assert chk.obstacle_hits(CarState(78.3, 0.0, 0.0)).size > 0
    # An agent touching the nose counts while the car drives at it, not while it stands or backs away.
    assert chk.hits_agents(CarState(20.0, 0.0, 0.0, speed=1.0), np.array([[22.1, 0.0, 0.3]]))
    assert not chk.hits_agents(CarState(20.0, 0.0, 0.0, speed=1.0), np.array([[22.3, 0.0, 0.3]]))
    assert not chk.hits_agents(CarState(20.0, 0.0, 0.0), np.array([[22.1, 0.0, 0.3]]))
    assert not chk.hits_agents(CarState(20.0, 0.0, 0.0, speed=-0.5), np.array([[22.1, 0.0, 0.3]]))
    bridge = CollisionChecker(bridge_scene, car)
    assert not bridge.in_water(CarState(0.0, 0.0, 0.0)) and bridge.obstacle_hits(CarState(0.0, 0.0, 0.0)).size == 0
    assert bridge.obstacle_hits(CarState(0.0, 1.8, 0.0)).size > 0  # the railing at y = 2.5
    assert bridge.in_water(CarState(0.0, 8.0, 0.0))



def test_fleet_collision_checks_equal_the_checks_car_by_car(building_scene, bridge_scene):
    """`obstacle_contacts` and `in_water_many` (one query for all cars) say what
    `obstacle_hits` and `in_water` say of each car, at the contacts' edges too."""
    car = CarConfig()
    rng = np.random.default_rng(0)
    for scene, states in [
            (building_scene, [CarState(20.0, 0.0, 0.0), CarState(77.9, 0.0, 0.0), CarState(78.3, 0.0, 0.0)]
             + [CarState(x, y, yaw) for x, y, yaw in rng.uniform([60, -20, -np.pi], [100, 20, np.pi], (40, 3))]),
            (bridge_scene, [CarState(0.0, 0.0, 0.0), CarState(0.0, 1.8, 0.0), CarState(0.0, 8.0, 0.0)]
             + [CarState(x, y, yaw) for x, y, yaw in rng.uniform([-20, -10, -np.pi], [20, 10, np.pi], (40, 3))])]:
        chk = CollisionChecker(scene, car)
        frames = chassis_frames(states, car, scene.surface_height)
        alone = [chk.obstacle_hits(s).size > 0 for s in states]
        assert chk.obstacle_contacts(states, frames).tolist() == alone and 3 < sum(alone) < len(states) - 3
        wet = [chk.in_water(s) for s in states]
        assert chk.in_water_many(states).tolist() == wet
    assert any(wet) and not all(wet)


def test_an_agent_walking_through_a_standing_car_is_no_collision_and_driving_into_one_is():
    """The scripted agents never yield: one walks into and on through a car that stands, which
    is not the car's collision; a car that drives into an agent collides, once."""
    from semnav.world.clutter import DynamicAgents

    agents = DynamicAgents(paths=(np.array([[-30.0, 0.0], [-45.0, 0.0]]),), speeds=np.array([1.2]),
                           radii=np.array([0.4]), phases=np.array([0.0]))
    standing = Sim3D(cross_intersection(), dynamic=agents)
    standing.reset(-40.0, 0.0, 0.0)
    touched = []
    for _ in range(120):  # the agent reaches the nose after 6.3 s and is through by 10.3 s
        step = standing.step(np.zeros(2))
        assert not step.collided
        touched.append(bool(standing.agent_contact.any()))
    assert any(touched) and not touched[-1]
    driving = Sim3D(cross_intersection(), dynamic=agents)
    driving.reset(-40.0, 0.0, 0.0)
    hits = [driving.step(np.array([1.0, 0.0])).collided for _ in range(60)]
    assert sum(hits) == 1


def test_sim_drives_down_a_road():
    sim = Sim3D(cross_intersection())
    step = sim.reset(-40.0, 0.0, 0.0)
    assert step.scan.shape == (36,) and not step.collided
    for _ in range(60):
        step = sim.step(np.array([1.0, 0.0]))
        assert not step.collided and not step.in_water
        assert np.all((step.scan >= 0) & (step.scan <= 15.0))
    assert step.state.x > -30.0 and abs(step.state.y) < 0.2
    assert step.velocity[0] == pytest.approx(sim.cfg.car.speed_max, abs=0.05)
    assert step.t == pytest.approx(6.0)


def test_both_patterns_see_the_railings_on_a_deck():
    """The MID360-like pattern (low mount, non-repetitive) and the spinning LiDAR (roof)
    make the same scan on a bridge deck: railings 2.5 m either side, open ends."""
    world = straight_bridge()
    scans = [Sim3D(world, Sim3DConfig(lidar=LidarConfig.preset(p))).reset(0, 0, 0).scan
             for p in ("spinning32", "mid360")]
    for scan in scans:
        assert scan[9] == pytest.approx(2.5, abs=0.15) and scan[27] == pytest.approx(2.5, abs=0.15)
        assert scan[0] == scan[18] == 15.0
    # Beams 1 and 35 graze the railing 13-16 m out: each pattern reads it at its own azimuths.
    assert np.abs(scans[0] - scans[1]).max() < 0.6


@pytest.mark.parametrize("pattern", ["spinning32", "mid360"])
def test_casting_only_the_scans_rays_gives_the_same_scan(pattern):
    """`scan_rays_only` casts the rays in the beams' windows and in the ground sectors under
    them (40% of a frame): on rural ground, over decks and past buildings the scans equal
    the whole frame's, bit for bit (range noise off, so both draw none)."""
    from dataclasses import replace

    from semnav.sim3d.lidar import directions, scan_ray_mask

    world = make_town("rural", 0)
    cfg = replace(LidarConfig.preset(pattern), range_noise=0.0)
    full = Sim3D(world, Sim3DConfig(lidar=cfg))
    lean = Sim3D(world, Sim3DConfig(lidar=replace(cfg, scan_rays_only=True)), scene=full.scene)
    share = scan_ray_mask(directions(cfg), cfg, ScanSpec()).mean()
    assert 0.35 < share < 0.45
    for pose in [(-60.0, 5.0, 0.3), (10.0, -40.0, 1.9), (45.0, 30.0, -2.5)]:
        a, b = full.reset(*pose), lean.reset(*pose)
        for _ in range(4):
            np.testing.assert_array_equal(a.scan, b.scan)
            assert len(b.cloud.points) < 0.5 * len(a.cloud.points)
            a, b = full.step(np.array([1.0, 0.5])), lean.step(np.array([1.0, 0.5]))
    with pytest.raises(ConfigError):
        Lidar3D(full.scene, replace(cfg, scan_rays_only=True))  # the rays depend on the scan they are cast for


def test_scans_from_the_rays_bearings_equal_the_arctangent_path():
    """The spinning pattern's clouds carry each return's bearing from its ray
    (`edge_clear_bearings`: every ray half a degree from a bin or sector edge), which spares
    the conversion its arctangents: on rural ground, over decks and past buildings, with
    range noise on, the scans are the ones atan2 of the points gives, bit for bit, for one
    cloud and many; a cloud converted for another layout ignores its bearings."""
    from dataclasses import replace

    from semnav.sim3d.lidar import clouds_to_scans

    world = make_town("rural", 0)
    sim = Sim3D(world, Sim3DConfig(lidar=LidarConfig(scan_rays_only=True)))
    spec, cfg = sim.cfg.spec, sim.cfg.lidar
    clouds = []
    for pose in [(-60.0, 5.0, 0.3), (10.0, -40.0, 1.9), (45.0, 30.0, -2.5)]:
        step = sim.reset(*pose)
        for _ in range(3):
            clouds.append(step.cloud)
            step = sim.step(np.array([1.0, 0.5]))
    assert all(c.bearing is not None and c.layout == (spec, cfg) for c in clouds)
    plain = [replace(c, bearing=None, layout=None) for c in clouds]
    np.testing.assert_array_equal(clouds_to_scans(clouds, spec, cfg), clouds_to_scans(plain, spec, cfg))
    for c, p in zip(clouds, plain):
        np.testing.assert_array_equal(cloud_to_scan(c, spec, cfg), cloud_to_scan(p, spec, cfg))
    wide = ScanSpec(n_beams=40)  # other bins: the bearings were cleared for 36 beams only
    np.testing.assert_array_equal(cloud_to_scan(clouds[0], wide, cfg), cloud_to_scan(plain[0], wide, cfg))


def test_rays_on_an_edge_give_no_bearings():
    from semnav.sim3d.lidar import edge_clear_bearings

    cfg, spec = LidarConfig(), ScanSpec()
    assert edge_clear_bearings(directions(cfg), cfg, spec) is not None
    conv, _ = cfg.beam_conversion(spec)
    on_bin_edge = np.array([[math.cos(conv.angle_min + 3 * conv.angle_increment),
                             math.sin(conv.angle_min + 3 * conv.angle_increment), 0.0]])
    on_sector_edge = np.array([[math.cos(math.radians(4.0)), math.sin(math.radians(4.0)), 0.0]])
    assert edge_clear_bearings(on_bin_edge, cfg, spec) is None
    assert edge_clear_bearings(on_sector_edge, cfg, spec) is None


def test_the_safety_scan_sees_what_falls_between_the_scans_beams():
    """With `safety_scan`, every ray is cast and the safety scan (180 bins of 2 deg) is each
    bin's nearest in-band return: a 0.4 m post 6 m ahead at 5 deg (between the scan's
    beams at 0 and 10 deg, outside their 2 deg windows) is in the safety scan at its range,
    and not in the scan, whose beams are the safety scan's every fifth bin."""
    from dataclasses import replace

    from shapely.geometry import box as shapely_box

    from semnav.world.model import Obstacle

    world = cross_intersection()
    bearing = math.radians(5.0)
    post = shapely_box(-0.2, -0.2, 0.2, 0.2)
    x, y = -30.0 + 6.0 * math.cos(bearing), 6.0 * math.sin(bearing)
    world = replace(world, obstacles=world.obstacles + [Obstacle("clutter", shapely.affinity.translate(post, x, y))])
    cfg = Sim3DConfig(lidar=replace(LidarConfig(), range_noise=0.0), safety_scan=True)
    step = Sim3D(world, cfg).reset(-30.0, 0.0, 0.0)
    assert step.safety_scan.shape == (180,)
    np.testing.assert_array_equal(step.scan, step.safety_scan[::5])
    assert step.safety_scan[2] == pytest.approx(5.8, abs=0.15)  # the bin of 4-6 deg: the post's face
    assert step.scan[0] > 10.0 and step.scan[1] > 10.0  # the scan's beams at 0 and 10 deg miss it
    with pytest.raises(ConfigError):
        Sim3DConfig(lidar=LidarConfig(scan_rays_only=True), safety_scan=True)  # the bins between beams unseen


# --- many cars at once ---------------------------------------------------------------------

def _two_fleets(base: Sim3D, starts: list) -> tuple[list, list]:
    """Two identical sets of forks of `base`, reset at `starts`: one to step alone, one together."""
    one, many = [base.fork(i) for i in range(len(starts))], [base.fork(i) for i in range(len(starts))]
    for s, p in zip(one + many, starts + starts):
        s.reset(*p)
    return one, many


@pytest.mark.parametrize("pattern", ["spinning32", "mid360"])
def test_step_many_equals_stepping_one_by_one(pattern):
    """Cars stepped together (all rays in one Embree call, clouds converted in one pass)
    get exactly what each gets from `Sim3D.step` alone: scans, clouds, labels, collisions,
    states, with moving agents in the scene and LiDAR noise on."""
    from semnav.sim3d.sim import step_many
    from semnav.world.clutter import make_dynamic_agents

    world = cross_intersection()
    base = Sim3D(world, Sim3DConfig(lidar=LidarConfig.preset(pattern)), dynamic=make_dynamic_agents(world, 6, seed=0))
    one, many = _two_fleets(base, [(-30.0, 0.5, 0.0), (-10.0, -1.0, 0.2), (0.5, -25.0, 1.5), (20.0, 1.0, math.pi)])
    rng = np.random.default_rng(0)
    for _ in range(6):
        accel = rng.uniform(-2, 2, size=(4, 2))
        alone = [s.step(a) for s, a in zip(one, accel)]
        together = step_many(many, accel)
        for a, b in zip(alone, together):
            np.testing.assert_array_equal(a.scan, b.scan)
            np.testing.assert_array_equal(a.cloud.points, b.cloud.points)
            np.testing.assert_array_equal(a.cloud.kinds, b.cloud.kinds)
            assert (a.behaviour, a.collided, a.in_water, a.state, a.t) == (b.behaviour, b.collided, b.in_water,
                                                                           b.state, b.t)
    assert len({float(s.scan.sum()) for s in together}) == 4  # four different places, four different scans


def test_step_many_skips_the_lidar_of_cars_that_do_not_sense():
    """A car whose method never reads the scan (`sense` False) is stepped, labelled and
    checked for collisions as before, with an all-NaN scan (REP-117: no reading); the
    sensed cars' scans are unchanged, noise included."""
    from semnav.sim3d.sim import step_many

    world = cross_intersection()
    base = Sim3D(world)
    one, many = _two_fleets(base, [(-30.0, 0.5, 0.0), (-10.0, -1.0, 0.2), (0.5, -25.0, 1.5)])
    rng = np.random.default_rng(1)
    for _ in range(4):
        accel = rng.uniform(-2, 2, size=(3, 2))
        alone = [s.step(a) for s, a in zip(one, accel)]
        together = step_many(many, accel, sense=[True, False, True])
        for k, (a, b) in enumerate(zip(alone, together)):
            assert (a.behaviour, a.collided, a.in_water, a.state, a.t) == (b.behaviour, b.collided, b.in_water,
                                                                           b.state, b.t)
            if k == 1:
                assert np.isnan(b.scan).all() and len(b.cloud.points) == 0
            else:
                np.testing.assert_array_equal(a.scan, b.scan)
    with pytest.raises(ConfigError):
        step_many(many, np.zeros((3, 2)), sense=[True, False])


def test_step_many_needs_forks_of_one_simulator():
    from semnav.errors import ConfigError
    from semnav.sim3d.sim import step_many

    a, b = Sim3D(cross_intersection()), Sim3D(cross_intersection())
    a.reset(-30.0, 0.0, 0.0)
    b.reset(-20.0, 0.0, 0.0)
    with pytest.raises(ConfigError, match="forks"):
        step_many([a, b], np.zeros((2, 2)))


def test_the_road_runs_level_onto_every_deck_of_a_flat_town():
    """No ditch at a deck's end (the carved channel and the cut under the deck once dug
    one of up to 2 m, which cars struck and their LiDAR read as a wall)."""
    from semnav.sim3d.scene import build_scene
    from semnav.world.towns import make_town

    scene = build_scene(make_town("suburban", 0))
    assert scene.decks
    for deck in scene.decks:
        for end, away in ((deck.start, -deck.axis), (deck.start + deck.axis * deck.length, deck.axis)):
            s = np.linspace(0.0, 6.0, 25)[:, None]
            ground = scene.surface_height(end[None] + away[None] * s)
            assert np.abs(ground - deck.top(end[None])[0]).max() < 0.05
