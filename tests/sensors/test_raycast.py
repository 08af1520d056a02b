import numpy as np
import pytest

from semnav.sensors.raycast import RayCaster, reference_scan
from semnav.sensors.scan import ScanSpec
from semnav.world.towns import make_town

SPEC = ScanSpec()


def square_room(half: float) -> np.ndarray:
    c = [(-half, -half), (half, -half), (half, half), (-half, half)]
    return np.array([[*c[k], *c[(k + 1) % 4]] for k in range(4)], dtype=float)


def both(segments, origins, yaws, disks=None, spec=SPEC):
    fast = RayCaster(segments, spec).scan(origins, yaws, disks)
    ref = reference_scan(segments, origins, yaws, spec, disks)
    return fast, ref


def test_square_room_centre_matches_geometry():
    fast, ref = both(square_room(5.0), np.zeros((1, 2)), np.zeros(1))
    theta = SPEC.angles
    # The nearest wall along angle theta is at 5 / max(|cos|, |sin|).
    expected = 5.0 / np.maximum(np.abs(np.cos(theta)), np.abs(np.sin(theta)))
    np.testing.assert_allclose(fast[0], expected, atol=1e-9)
    np.testing.assert_allclose(ref[0], expected, atol=1e-9)


def test_single_wall_at_known_distance_and_heading():
    wall = np.array([[3.0, -100.0, 3.0, 100.0]])
    for yaw in (0.0, np.pi / 2, -2.0):
        fast, ref = both(wall, np.zeros((1, 2)), np.array([yaw]))
        world_angle = yaw + SPEC.angles
        cos = np.cos(world_angle)
        expected = np.where(cos > 1e-12, np.minimum(3.0 / np.where(cos > 1e-12, cos, 1.0), SPEC.range_max),
                            SPEC.range_max)
        np.testing.assert_allclose(fast[0], expected, atol=1e-9)
        np.testing.assert_allclose(ref[0], expected, atol=1e-9)


def test_corridor_side_walls():
    walls = np.array([[-200.0, 2.0, 200.0, 2.0], [-200.0, -1.0, 200.0, -1.0]])
    fast, _ = both(walls, np.zeros((1, 2)), np.zeros(1))
    s = np.sin(SPEC.angles)
    expected = np.where(s > 1e-12, 2.0 / np.where(s > 1e-12, s, 1), np.where(s < -1e-12, 1.0 / -np.where(s < -1e-12, s, -1), SPEC.range_max))
    np.testing.assert_allclose(fast[0], np.minimum(expected, SPEC.range_max), atol=1e-9)
    assert fast[0, 9] == pytest.approx(2.0)  # 90 degrees: the left wall
    assert fast[0, 27] == pytest.approx(1.0)  # 270 degrees: the right wall
    assert fast[0, 0] == SPEC.range_max  # straight down the corridor


def test_disk_range_is_distance_minus_radius():
    disks = np.array([[5.0, 0.0, 1.0]])
    fast, ref = both(np.zeros((0, 4)), np.zeros((1, 2)), np.zeros(1), disks)
    assert fast[0, 0] == pytest.approx(4.0)
    assert ref[0, 0] == pytest.approx(4.0)
    assert fast[0, 18] == SPEC.range_max


@pytest.mark.parametrize("town", ["suburban", "rural"])
def test_fast_matches_reference_on_towns(town):
    world = make_town(town, 3)
    rng = np.random.default_rng(1)
    xmin, ymin, xmax, ymax = world.bounds
    # Include robots far outside the grid: the kernel falls back to testing everything.
    origins = rng.uniform([xmin - 40, ymin - 40], [xmax + 40, ymax + 40], size=(300, 2))
    yaws = rng.uniform(-np.pi, np.pi, 300)
    disks = np.column_stack([origins[:5] + 3.0, np.full(5, 0.4)])
    caster = RayCaster(world.segments, SPEC, bounds=world.bounds)
    fast = caster.scan(origins, yaws, disks)
    ref = reference_scan(world.segments, origins, yaws, SPEC, disks)
    np.testing.assert_allclose(fast, ref, atol=1e-9, rtol=0)
    assert (fast < SPEC.range_max).mean() > 0.05  # the test sees walls, not only empty space


def test_min_distance_matches_brute_force():
    world = make_town("urban", 0)
    caster = RayCaster(world.segments, SPEC, bounds=world.bounds)
    rng = np.random.default_rng(2)
    pts = rng.uniform(world.bounds[:2], world.bounds[2:], size=(500, 2))
    got = caster.min_distance(pts)
    a, b = world.segments[:, :2], world.segments[:, 2:]
    e = b - a
    t = np.clip(((pts[:, None] - a) * e).sum(-1) / (e * e).sum(-1), 0, 1)
    brute = np.linalg.norm(pts[:, None] - (a + t[..., None] * e), axis=-1).min(axis=1)
    near = brute < caster.cell  # the grid answers exactly within one cell
    np.testing.assert_allclose(got[near], brute[near], atol=1e-9)
    assert np.all(got[~near] >= caster.cell - 1e-9)


def test_scanspec_sanitize_rep117():
    spec = ScanSpec(n_beams=4, range_max=10.0)
    out = spec.sanitize(np.array([np.inf, -np.inf, np.nan, 12.0]))
    np.testing.assert_array_equal(out, [10.0, 0.0, 10.0, 10.0])
    assert ScanSpec(n_beams=4, range_max=10.0, invalid_fill=0.0).sanitize(np.array([np.nan, 1, 2, 3]))[0] == 0.0
    with pytest.raises(ValueError, match="expected"):
        spec.sanitize(np.zeros(5))


def test_serial_and_parallel_builds_have_their_own_cache_entries_and_keep_torch_threads():
    """numba keys its disk cache by function name, not by `parallel`: the two builds need
    their own names, or one can load the other's code (seen: torch reset to 2 threads in
    every navigator step). Small batches must leave torch's thread count alone."""
    import torch

    from semnav.sensors import raycast

    for serial, parallel in ((raycast._cast_grid_serial, raycast._cast_grid_parallel),
                             (raycast._nearest_serial, raycast._nearest_parallel)):
        assert serial.py_func.__qualname__ != parallel.py_func.__qualname__
        assert not serial.targetoptions.get("parallel") and parallel.targetoptions.get("parallel")
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        caster = RayCaster(square_room(5.0), SPEC)
        points = np.random.default_rng(0).uniform(-4, 4, (25, 2))
        caster.scan(points, np.zeros(25))
        caster.min_distance(points)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
