"""3D LiDAR: beam patterns, ray casting against a `Scene3D`, moving agents, and the
point cloud -> ScanSpec scan step (issue 8, part 2).

Patterns (directions in the sensor frame: x forward, y left, z up, REP-103):

- `spinning32`: a 32-channel spinning LiDAR laid out like a Velodyne HDL-32E: channels
  evenly spaced from -30.67 to +10.67 degrees elevation, one firing per `h_resolution`
  degrees of azimuth; the same pattern every revolution.
- `mid360`: a non-repetitive pattern in the manner of a Livox MID-360 (360 degrees of
  azimuth, -7 to +52 degrees of elevation, 200k points/s): each frame continues a
  two-dimensional low-discrepancy (R2, plastic-number) sequence, so successive frames
  fill the field of view in between one another instead of repeating it.

Ray casting is by Embree (the `embreex` package) over the scene's static mesh; moving
agents (pedestrians, carts: vertical cylinders on the ground) are intersected
analytically in the same call, and the nearer hit wins. `BruteForceCaster` is the plain
numpy Moller-Trumbore reference the fast path is tested against (small scenes only).

The scan: points are kept in a height band (by default 0.3-2.5 m) above the ground
estimated under each point (`semnav.sensors.cloud`, issue 15), so the ground, water and
roofs are dropped while fences, railings, clutter, walls and people are kept, on slopes,
swells and bumps as on flat ground; then binned by `semnav.sensors.pc2scan.pointcloud_to_ranges`,
i.e. with pointcloud_to_laserscan semantics, each beam reading the nearest return within
`beam_width` (2 deg) of its direction, as the 2D simulator's single-ray beams do
(`LidarConfig.beam_stride`). `ground_relative=False` gives the band of issue 8 instead:
fixed in the sensor frame, above the ground under the sensor; `beam_width=None` the nearest
return over the beam's whole bin.

Many cars in one scene: `capture_many` casts every car's rays in one Embree call and
`clouds_to_scans` converts all their clouds at once; `Lidar3D.capture` and
`cloud_to_scan` (one car) are the reference they are tested against.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from semnav.errors import ConfigError, SemnavError
from semnav.sensors.pc2scan import PointCloudToScanConfig, pointcloud_to_ranges, pointclouds_to_ranges
from semnav.sensors.cloud import GroundConfig
from semnav.sensors.scan import ScanSpec
from semnav.sim3d.scene import FACE_KIND_ID, Scene3D

PATTERNS = ("spinning32", "mid360")
AGENT_KIND = len(FACE_KIND_ID)  # kind id of a return from a moving agent (after the face kinds)
_PLASTIC = 1.32471795724474602596  # the plastic number; R2 sequence steps are 1/g and 1/g^2


@dataclass(frozen=True)
class LidarConfig:
    """A 3D LiDAR and its mounting. Defaults: a 32-channel spinning LiDAR on a car's roof."""

    pattern: str = "spinning32"  # "spinning32" or "mid360"
    channels: int = 32  # spinning32: number of channels
    elevation: tuple[float, float] = (-30.67, 10.67)  # deg, spinning32: lowest and highest channel
    h_resolution: float = 1.0  # deg of azimuth between firings (spinning32); 0.2 is the HDL-32E's at 10 Hz
    mid360_fov: tuple[float, float] = (-7.0, 52.0)  # deg of elevation, mid360
    mid360_points: int = 20000  # points per frame, mid360 (200k points/s at 10 Hz)
    max_range: float = 40.0  # m, farther surfaces give no return
    range_noise: float = 0.02  # m, standard deviation of Gaussian range noise (0 turns it off)
    mount_height: float = 1.7  # m, sensor above the ground under the vehicle's centre
    band: tuple[float, float] = (0.3, 2.5)  # m above the ground kept for the scan
    ground_relative: bool = True  # band above the ground under each point (issue 15); False: under the sensor
    beam_width: float | None = 2.0  # deg of azimuth around each beam whose nearest return it reads; None: its whole bin
    scan_rays_only: bool = False  # cast only the rays whose returns can reach the scan (`scan_ray_mask`):
    #                               the same scan from about 40% of the rays; the cloud holds only their returns

    def __post_init__(self) -> None:
        if self.pattern not in PATTERNS:
            raise ConfigError(f"unknown LiDAR pattern {self.pattern!r}; expected one of {', '.join(PATTERNS)}")
        if self.channels < 1 or self.h_resolution <= 0 or self.mid360_points < 1:
            raise ConfigError("LidarConfig needs channels >= 1, h_resolution > 0 deg and mid360_points >= 1")
        if not 0 < self.max_range or self.range_noise < 0:
            raise ConfigError("LidarConfig needs max_range > 0 m and range_noise >= 0 m")
        if not self.band[0] < self.band[1]:
            raise ConfigError(f"LidarConfig.band must be (low, high) metres with low < high, got {self.band}")
        if self.beam_width is not None and not 0 < self.beam_width <= 360:
            raise ConfigError(f"LidarConfig.beam_width must be None or in (0, 360] deg, got {self.beam_width}")

    @classmethod
    def preset(cls, pattern: str) -> "LidarConfig":
        """The mounting each pattern is meant for. spinning32: on the roof (1.7 m). mid360:
        low (0.6 m, bumper height), because its field of view starts only 7 degrees below
        the horizon: on a roof it would miss a 1 m railing closer than 6 m. (The car's
        own body is not modelled as an occluder.)"""
        if pattern == "mid360":
            return cls(pattern="mid360", mount_height=0.6)
        return cls(pattern=pattern)

    def scan_conversion(self, spec: ScanSpec) -> PointCloudToScanConfig:
        """The pointcloud_to_laserscan parameters for `spec`: the band above the ground
        estimated under each point (the ground under the sensor at -mount_height in its
        frame), or with `ground_relative` off, the band in the sensor frame."""
        if self.ground_relative:
            return PointCloudToScanConfig.for_spec(spec, min_height=self.band[0], max_height=self.band[1],
                                                   ground=GroundConfig(sensor_ground_z=-self.mount_height))
        return PointCloudToScanConfig.for_spec(spec, min_height=self.band[0] - self.mount_height,
                                               max_height=self.band[1] - self.mount_height)

    def beam_stride(self, spec: ScanSpec) -> int:
        """How many window widths fit between two beams of `spec` (1: the whole bin).

        The 2D simulator's beams are single rays, and the 2D-trained perception reads them so;
        the nearest return over a whole 10 deg bin (pointcloud_to_laserscan with one bin per
        beam) reads a wall met at an angle, or a corner, nearer than the ray does, and costs
        the classifier 10-20 points of macro recall (docs/RESULTS.md, issue 15). So a beam
        reads its nearest return within `beam_width` of its direction, the window widened to
        hold at least two firing columns of a spinning LiDAR and 20 points of a mid360 frame
        (on average), so that no beam is left unsampled (read as free space it never saw)."""
        if self.beam_width is None:
            return 1
        floor = 2 * self.h_resolution if self.pattern == "spinning32" else 360.0 * 20 / self.mid360_points
        width = max(self.beam_width, floor)
        return max(1, int(np.floor(360.0 / spec.n_beams / width + 1e-9)))

    def beam_conversion(self, spec: ScanSpec) -> tuple[PointCloudToScanConfig, int]:
        """(conversion, stride): the band of `scan_conversion` over `stride` times as many
        bins, centred on finer beams; every `stride`-th bin is centred on a beam of `spec`,
        and those bins are its scan (see `beam_stride`)."""
        k = self.beam_stride(spec)
        fine = ScanSpec(n_beams=spec.n_beams * k, range_max=spec.range_max, angle_min=spec.angle_min,
                        invalid_fill=spec.invalid_fill)
        return self.scan_conversion(fine), k

    def to_dict(self) -> dict:
        return asdict(self)


def scan_ray_mask(dirs: np.ndarray, cfg: LidarConfig, spec: ScanSpec, margin_deg: float = 0.05) -> np.ndarray:
    """(N,) True for the sensor-frame directions whose returns can change the scan of `spec`.

    A beam reads only the returns in its window (`LidarConfig.beam_conversion`); with the
    ground-relative band, the ground under a point is estimated from the returns of its own
    ground sector alone (`semnav.sensors.cloud`). So the rays that matter are those in a
    ground sector that holds part of a window (those in a window, without the ground-relative
    band): about 40% of a frame's. The scan of those rays equals the whole frame's, bit for
    bit without range noise (a test); every interval is widened by `margin_deg` so that the
    rounding of a return's azimuth never moves it out of the set."""
    conv, k = cfg.beam_conversion(spec)
    az = np.mod(np.arctan2(dirs[:, 1], dirs[:, 0]), 2 * np.pi)
    margin = np.deg2rad(margin_deg)
    inc = conv.angle_increment
    starts = conv.angle_min + np.arange(0, conv.n_bins, k) * inc  # the windows [start, start + inc)
    if conv.ground is not None:
        width, n = 2 * np.pi / conv.ground.sectors, conv.ground.sectors
        origin = 0.0
    else:
        width, n, origin = inc, conv.n_bins, conv.angle_min
    used = np.zeros(n, dtype=bool)
    for start in starts:
        first = int(np.floor((start - margin - origin) / width))
        last = int(np.floor((start + inc + margin - origin) / width))
        used[np.arange(first, last + 1) % n] = True
    lo = np.floor((az - margin - origin) / width).astype(np.int64) % n
    hi = np.floor((az + margin - origin) / width).astype(np.int64) % n
    return used[lo] | used[hi]


def edge_clear_bearings(dirs: np.ndarray, cfg: LidarConfig, spec: ScanSpec, margin: float = 1e-9) -> np.ndarray | None:
    """(N,) bearings atan2(y, x) rad of sensor-frame directions, if every one lies farther
    than `margin` rad from every edge of the bins and ground sectors of `cfg`'s conversion
    for `spec` (`LidarConfig.beam_conversion`); else None.

    A return's point is its ray's direction times its range, so its own atan2 differs from
    the ray's by a few ulp (1e-15 rad): with the margin, it falls in the same bin and sector,
    and the conversion can take the ray's bearing instead of an arctangent per point. The
    spinning pattern fires at half-degree steps, half a degree from every edge."""
    conv, _ = cfg.beam_conversion(spec)
    bearing = np.arctan2(dirs[:, 1], dirs[:, 0])
    edges = [(conv.angle_min, conv.angle_increment)]
    if conv.ground is not None:
        edges.append((0.0, 2 * np.pi / conv.ground.sectors))
    for origin, width in edges:
        q = np.mod(bearing - origin, 2 * np.pi) / width
        if (np.abs(q - np.rint(q)) * width <= margin).any():
            return None
    return bearing


def directions(cfg: LidarConfig, frame: int = 0) -> np.ndarray:
    """(N, 3) float64 unit beam directions of one frame, in the sensor frame."""
    if cfg.pattern == "spinning32":
        el = np.deg2rad(np.linspace(cfg.elevation[0], cfg.elevation[1], cfg.channels))
        # Firings at half-steps: no ray lies on a scan bin's edge (5 deg + k 10 deg), where
        # float rounding alone would decide its bin.
        az = np.deg2rad((np.arange(int(round(360.0 / cfg.h_resolution))) + 0.5) * cfg.h_resolution)
        el, az = np.meshgrid(el, az)
        el, az = el.ravel(), az.ravel()
    else:
        k = frame * cfg.mid360_points + np.arange(1, cfg.mid360_points + 1, dtype=np.float64)
        u = np.mod(0.5 + k / _PLASTIC, 1.0)
        v = np.mod(0.5 + k / _PLASTIC ** 2, 1.0)
        az = 2 * np.pi * u
        lo, hi = np.deg2rad(cfg.mid360_fov)
        # Uniform over the band of the sphere (area element cos(el)), as a dome sensor covers it.
        el = np.arcsin(np.sin(lo) + v * (np.sin(hi) - np.sin(lo)))
    return np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


class EmbreeCaster:
    """First hits of many rays against a scene's mesh, by Embree (package `embreex`)."""

    name = "embree"

    def __init__(self, scene: Scene3D) -> None:
        try:
            from embreex import rtcore_scene
            from embreex.mesh_construction import TriangleMesh
        except ImportError as e:
            raise SemnavError("3D LiDAR ray casting needs embreex: pip install 'semnav[sim3d]' "
                              "(or pip install embreex)") from e
        self._scene = rtcore_scene.EmbreeScene()
        # Keep the triangle buffer alive as long as the scene: Embree reads it in place.
        self._triangles = np.ascontiguousarray(scene.vertices[scene.faces], dtype=np.float32)
        TriangleMesh(self._scene, self._triangles)

    def cast(self, origins: np.ndarray, dirs: np.ndarray, far: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """(t (N,) float64 m, inf on a miss; face index (N,) int64, -1 on a miss). A hit
        farther than `far` m may read as a miss (every caster's contract): Embree stops
        looking there, which saved a tenth of the LiDAR's casting time at its 40 m range."""
        o = np.ascontiguousarray(origins, dtype=np.float32)
        d = np.ascontiguousarray(dirs, dtype=np.float32)
        if np.isfinite(far):
            # One float32 step past `far`, so that a hit at `far` itself is still found.
            dists = np.full(len(o), np.nextafter(np.float32(far), np.float32(np.inf)), np.float32)
            out = self._scene.run(o, d, dists=dists, output=1)
        else:
            out = self._scene.run(o, d, output=1)
        face = out["primID"].astype(np.int64)
        t = np.where(face >= 0, out["tfar"].astype(np.float64), np.inf)
        return t, face


class Open3DCaster:
    """The same query by Open3D's RaycastingScene (optional; measured in the benchmark)."""

    name = "open3d"

    def __init__(self, scene: Scene3D) -> None:
        try:
            import open3d as o3d
        except ImportError as e:
            raise SemnavError("the Open3D caster needs open3d: pip install open3d") from e
        self._o3d = o3d
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(scene.vertices, np.float32)),
                                  o3d.core.Tensor(np.ascontiguousarray(scene.faces, np.uint32)))

    def cast(self, origins: np.ndarray, dirs: np.ndarray, far: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        rays = self._o3d.core.Tensor(np.hstack([origins, dirs]).astype(np.float32))
        ans = self._scene.cast_rays(rays)
        t = ans["t_hit"].numpy().astype(np.float64)
        face = ans["primitive_ids"].numpy().astype(np.int64)
        miss = ~np.isfinite(t)
        face[miss] = -1
        return t, face


class BruteForceCaster:
    """Reference: every ray against every triangle (Moller-Trumbore), in numpy chunks.
    Obviously correct and slow: for small scenes and tests."""

    name = "numpy-bruteforce"

    def __init__(self, scene: Scene3D, chunk: int = 2_000_000) -> None:
        tri = scene.triangles
        self.v0 = tri[:, 0]
        self.e1 = tri[:, 1] - tri[:, 0]
        self.e2 = tri[:, 2] - tri[:, 0]
        self.chunk = chunk

    def cast(self, origins: np.ndarray, dirs: np.ndarray, far: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        origins = np.asarray(origins, np.float64)
        dirs = np.asarray(dirs, np.float64)
        n = len(origins)
        t_out = np.full(n, np.inf)
        f_out = np.full(n, -1, np.int64)
        step = max(1, self.chunk // max(1, len(self.v0)))
        for s in range(0, n, step):
            o, d = origins[s:s + step, None], dirs[s:s + step, None]
            p = np.cross(d, self.e2)
            det = np.sum(self.e1 * p, axis=-1)
            ok = np.abs(det) > 1e-12
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            tv = o - self.v0
            u = np.sum(tv * p, axis=-1) * inv
            q = np.cross(tv, self.e1)
            v = np.sum(d * q, axis=-1) * inv
            t = np.sum(self.e2 * q, axis=-1) * inv
            hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
            t = np.where(hit, t, np.inf)
            best = np.argmin(t, axis=1)
            tb = t[np.arange(len(t)), best]
            t_out[s:s + step] = tb
            f_out[s:s + step] = np.where(np.isfinite(tb), best, -1)
        return t_out, f_out


def make_caster(scene: Scene3D, backend: str = "embree"):
    """A ray caster for `scene`: "embree" (default), "open3d" or "numpy" (reference)."""
    if backend == "embree":
        return EmbreeCaster(scene)
    if backend == "open3d":
        return Open3DCaster(scene)
    if backend == "numpy":
        return BruteForceCaster(scene)
    raise ConfigError(f"unknown ray casting backend {backend!r}; expected embree, open3d or numpy")


def cast_cylinders(origin: np.ndarray, dirs: np.ndarray, cylinders: np.ndarray) -> np.ndarray:
    """Distance (N,) along each ray from one `origin` (3,) to the nearest of K vertical
    cylinders (K, 5: x, y, radius, z_bottom, z_top), side or top; inf where none is hit."""
    n = len(dirs)
    if len(cylinders) == 0:
        return np.full(n, np.inf)
    c = np.asarray(cylinders, np.float64)
    ox, oy, oz = origin
    dx, dy, dz = dirs[:, 0:1], dirs[:, 1:2], dirs[:, 2:3]
    px, py = ox - c[:, 0], oy - c[:, 1]  # (K,)
    a = dx * dx + dy * dy  # (N, 1)
    b = 2 * (dx * px + dy * py)  # (N, K)
    cc = px * px + py * py - c[:, 2] ** 2  # (K,)
    disc = b * b - 4 * a * cc
    ok = (disc >= 0) & (a > 1e-12)
    sq = np.sqrt(np.where(ok, disc, 0.0))
    denom = np.where(a > 1e-12, 2 * a, 1.0)
    best = np.full(disc.shape, np.inf)
    for t in ((-b - sq) / denom, (-b + sq) / denom):
        z = oz + t * dz
        side = ok & (t > 1e-9) & (z >= c[:, 3]) & (z <= c[:, 4])
        best = np.where(side & (t < best), t, best)
    # Top disk: the plane z = z_top inside the radius.
    with np.errstate(divide="ignore", invalid="ignore"):  # horizontal rays never reach the plane
        tt = (c[:, 4] - oz) / dz
        hx, hy = ox + tt * dx - c[:, 0], oy + tt * dy - c[:, 1]
    top = np.isfinite(tt) & (tt > 1e-9) & (hx * hx + hy * hy <= c[:, 2] ** 2)
    best = np.where(top & (tt < best), tt, best)
    return best.min(axis=1)


@dataclass
class Cloud:
    """One LiDAR frame: hit points in the sensor frame (M, 3) m, and what each hit (M,):
    a FACE_KINDS id, or AGENT_KIND for a moving agent. `bearing` (M,) rad: each point's
    atan2(y, x) from its ray, for the scan layout `layout` (ScanSpec, LidarConfig) whose
    edges no ray lies near (`edge_clear_bearings`); None when not known."""

    points: np.ndarray
    kinds: np.ndarray
    bearing: np.ndarray | None = None
    layout: tuple[ScanSpec, LidarConfig] | None = None


class Lidar3D:
    """A LiDAR of `cfg` looking into one scene. With `cfg.scan_rays_only`, only the rays
    whose returns can reach the scan of `spec` are cast (`scan_ray_mask`)."""

    def __init__(self, scene: Scene3D, cfg: LidarConfig = LidarConfig(), backend: str = "embree",
                 seed: int = 0, spec: ScanSpec | None = None) -> None:
        if cfg.scan_rays_only and spec is None:
            raise ConfigError("LidarConfig.scan_rays_only needs the ScanSpec of the scan the rays are cast for")
        self.scene = scene
        self.cfg = cfg
        self.spec = spec
        self.caster = make_caster(scene, backend)
        self.rng = np.random.default_rng(seed)
        self._fixed = self._kept(directions(cfg)) if cfg.pattern == "spinning32" else None
        # The fixed pattern's bearings, found once, spare the scan conversion an arctangent per
        # return (a third of its time; `edge_clear_bearings`).
        self._bearing = (edge_clear_bearings(self._fixed, cfg, spec)
                         if self._fixed is not None and spec is not None else None)
        self.frame = 0

    def _kept(self, dirs: np.ndarray) -> np.ndarray:
        return dirs[scan_ray_mask(dirs, self.cfg, self.spec)] if self.cfg.scan_rays_only else dirs

    def next_directions(self) -> np.ndarray:
        """The sensor-frame directions (N, 3) of the next frame; advances the frame counter."""
        dirs = self._fixed if self._fixed is not None else self._kept(directions(self.cfg, self.frame))
        self.frame += 1
        return dirs

    def capture(self, position: np.ndarray, rotation: np.ndarray, cylinders: np.ndarray | None = None) -> Cloud:
        """One frame from a sensor at world `position` (3,) whose axes are the columns of
        `rotation` (3, 3); `cylinders` (K, 5) are moving agents in the world frame."""
        dirs_s = self.next_directions()
        dirs_w = dirs_s @ np.asarray(rotation, np.float64).T
        origin = np.asarray(position, np.float64)
        t, face = self.caster.cast(np.broadcast_to(origin, dirs_w.shape), dirs_w, self.cfg.max_range)
        kinds = np.where(face >= 0, self.scene.face_kind[np.maximum(face, 0)], -1).astype(np.int64)
        return _clouds([self], [origin], [dirs_s], [dirs_w], t, kinds, [cylinders])[0]


def cloud_to_scan(cloud: Cloud | np.ndarray, spec: ScanSpec, cfg: LidarConfig,
                  return_index: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """The ScanSpec scan (n_beams,) float32 of one sensor-frame cloud, through
    pointcloud_to_laserscan semantics with the height band of `cfg`, each beam the nearest
    return within its window (`LidarConfig.beam_conversion`). A beam with no return in the
    band reads +inf (REP-117 no return), hence range_max. With `return_index`, also the
    index (n_beams,) of the point that set each beam (-1: none)."""
    points = cloud.points if isinstance(cloud, Cloud) else cloud
    conv, k = cfg.beam_conversion(spec)
    ranges, winner = pointcloud_to_ranges(points, conv, return_index=True, bearing=_bearings([cloud], spec, cfg))
    scan = spec.sanitize(ranges[::k]).astype(np.float32)
    return (scan, winner[::k]) if return_index else scan


def capture_many(lidars: Sequence["Lidar3D"], positions: Sequence[np.ndarray], rotations: Sequence[np.ndarray],
                 cylinders: Sequence[np.ndarray | None] | None = None) -> list[Cloud]:
    """One frame from each of many LiDARs looking into the same scene, all rays in one call
    of the shared caster. Cloud i equals `lidars[i].capture(positions[i], rotations[i],
    cylinders[i])` (same rays, same noise from each LiDAR's own generator, same frame
    counter advance). The LiDARs must share one caster and one config (`Sim3D.fork`)."""
    n = len(lidars)
    if n == 0:
        return []
    first = lidars[0]
    if any(lid.caster is not first.caster or lid.cfg != first.cfg or lid.spec != first.spec for lid in lidars):
        raise ConfigError("capture_many needs LiDARs that share one ray caster and one LidarConfig "
                          "(forks of one Sim3D); capture them one by one otherwise")
    cylinders = [None] * n if cylinders is None else list(cylinders)
    dirs_s, dirs_w = [], []
    for lid, rot in zip(lidars, rotations):
        d = lid.next_directions()
        dirs_s.append(d)
        dirs_w.append(d @ np.asarray(rot, np.float64).T)
    counts = np.array([len(d) for d in dirs_s])
    origins = [np.asarray(p, np.float64) for p in positions]
    t_all, face_all = first.caster.cast(np.repeat(np.asarray(origins), counts, axis=0), np.concatenate(dirs_w),
                                        first.cfg.max_range)
    kinds_all = np.where(face_all >= 0, first.scene.face_kind[np.maximum(face_all, 0)], -1).astype(np.int64)
    return _clouds(lidars, origins, dirs_s, dirs_w, t_all, kinds_all, cylinders)


def _clouds(lidars: Sequence[Lidar3D], origins: Sequence[np.ndarray], dirs_s: Sequence[np.ndarray],
            dirs_w: Sequence[np.ndarray], t: np.ndarray, kinds: np.ndarray,
            cylinders: Sequence[np.ndarray | None]) -> list[Cloud]:
    """The frames of LiDARs of one config from their rays' scene hits: `t` and `kinds` hold
    every LiDAR's rays in turn (LiDAR i's directions `dirs_s[i]` in its frame, `dirs_w[i]`
    in the world's, from `origins[i]`). Moving agents `cylinders[i]` in front of the scene,
    returns beyond max_range dropped, range noise from each LiDAR's own generator; all
    LiDARs' rays in one pass of each array operation (one pass per car cost 0.3 ms a car)."""
    cfg = lidars[0].cfg
    starts = np.cumsum([0] + [len(d) for d in dirs_s])
    t, kinds = t.copy(), kinds.copy()
    for i, cyl in enumerate(cylinders):
        if cyl is not None and len(cyl):
            near = np.hypot(cyl[:, 0] - origins[i][0], cyl[:, 1] - origins[i][1]) < cfg.max_range + 2.0
            rays = slice(starts[i], starts[i + 1])
            t_agent = cast_cylinders(origins[i], dirs_w[i], cyl[near])
            agent = t_agent < t[rays]
            t[rays] = np.where(agent, t_agent, t[rays])
            kinds[rays] = np.where(agent, AGENT_KIND, kinds[rays])
    keep = t <= cfg.max_range
    before = np.concatenate([[0], np.cumsum(keep)])
    kept = before[starts[1:]] - before[starts[:-1]]  # returns kept per LiDAR
    t, kinds = t[keep], kinds[keep]
    if cfg.range_noise > 0:
        t = t + np.concatenate([lid.rng.normal(0.0, cfg.range_noise, size=m) for lid, m in zip(lidars, kept)])
    # Forks share one fixed pattern: each kept return's ray is its index modulo the pattern's
    # length, read from the pattern instead of from every car's copy of it.
    shared = len(dirs_s[0]) > 0 and all(d is dirs_s[0] for d in dirs_s)
    ray = np.flatnonzero(keep) % len(dirs_s[0]) if shared else None
    points = (dirs_s[0][ray] if shared else np.concatenate(dirs_s)[keep]) * t[:, None]
    splits = np.cumsum(kept)[:-1]
    layout = (lidars[0].spec, cfg)
    known = all(lid._bearing is not None and d is lid._fixed for lid, d in zip(lidars, dirs_s))
    if not known:
        return [Cloud(p, k) for p, k in zip(np.split(points, splits), np.split(kinds, splits))]
    bearings = [lid._bearing for lid in lidars]
    bearing = bearings[0][ray] if shared and all(b is bearings[0] for b in bearings) else np.concatenate(bearings)[keep]
    behind = t <= 0  # noise carried a return nearer than 5 cm through the sensor: its own bearing
    if behind.any():
        bearing[behind] = np.arctan2(points[behind, 1], points[behind, 0])
    return [Cloud(p, k, b, layout)
            for p, k, b in zip(np.split(points, splits), np.split(kinds, splits), np.split(bearing, splits))]


def clouds_to_scans(clouds: Sequence[Cloud | np.ndarray], spec: ScanSpec, cfg: LidarConfig) -> np.ndarray:
    """Scans (n_clouds, n_beams) float32 of many sensor-frame clouds in one pass (each with
    its own ground estimate); row i equals `cloud_to_scan(clouds[i], spec, cfg)`."""
    return clouds_to_scans_and_bins(clouds, spec, cfg)[0]


def safety_spec(spec: ScanSpec, cfg: LidarConfig) -> ScanSpec:
    """The layout of the safety scan of `clouds_to_scans_and_bins`: the conversion's fine
    bins (`LidarConfig.beam_conversion`), 2 deg each by default, beam 0 on `spec`'s."""
    k = cfg.beam_stride(spec)
    return ScanSpec(n_beams=spec.n_beams * k, range_max=spec.range_max, angle_min=spec.angle_min)


def clouds_to_scans_and_bins(clouds: Sequence[Cloud | np.ndarray], spec: ScanSpec,
                             cfg: LidarConfig) -> tuple[np.ndarray, np.ndarray]:
    """(scans (n_clouds, n_beams), safety scans (n_clouds, n_bins)) float32 of many clouds
    in one pass. A scan beam is the nearest in-band return within its window; a safety
    scan bin the nearest over its whole bin (`safety_spec`), so that, from a frame of every
    ray, nothing in the band between two beams of the scan goes unseen. (From a frame of
    `scan_rays_only`, the bins between the beams' windows are empty: read as free.)"""
    points = [c.points if isinstance(c, Cloud) else np.asarray(c) for c in clouds]
    fine = safety_spec(spec, cfg)
    if not points:
        return np.zeros((0, spec.n_beams), np.float32), np.zeros((0, fine.n_beams), np.float32)
    conv, k = cfg.beam_conversion(spec)
    cloud = np.repeat(np.arange(len(points)), [len(p) for p in points])
    ranges = pointclouds_to_ranges(np.concatenate(points), cloud, len(points), conv, _bearings(clouds, spec, cfg))
    return spec.sanitize(ranges[:, ::k]).astype(np.float32), fine.sanitize(ranges).astype(np.float32)


def _bearings(clouds: Sequence[Cloud | np.ndarray], spec: ScanSpec, cfg: LidarConfig) -> np.ndarray | None:
    """The clouds' points' bearings, concatenated, if every cloud knows them for this scan
    layout (`Cloud.layout`); else None (the conversion takes the arctangents)."""
    if all(isinstance(c, Cloud) and c.bearing is not None and c.layout == (spec, cfg) for c in clouds):
        return np.concatenate([c.bearing for c in clouds])
    return None


def rays_per_frame(cfg: LidarConfig) -> int:
    """Number of beams fired per frame."""
    return cfg.mid360_points if cfg.pattern == "mid360" else len(directions(cfg))
