"""Map distortions: invariants of each transform, the fade, and Table I."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Polygon

from semnav.errors import ConfigError
from semnav.maps.distortions import (TABLE1_CONDITIONS, Distortion, SectionWarp, apply_homography, distort_map,
                                     parse_distortions, section_warp, skew_homography)
from semnav.maps.overhead import OverheadMap
from semnav.world.towns import make_town

CENTER = np.array([10.0, -5.0])


def _warp(d: Distortion, seed: int = 0, r_in: float = 30.0, r_out: float = 90.0) -> SectionWarp:
    return section_warp(d, CENTER, r_in, r_out, np.random.default_rng(seed))


def _inner_points(n=40, seed=1):
    rng = np.random.default_rng(seed)
    r, a = 29.0 * np.sqrt(rng.random(n)), rng.uniform(0, 2 * np.pi, n)
    return CENTER + np.column_stack([r * np.cos(a), r * np.sin(a)])


def _pairwise(p):
    return np.linalg.norm(p[:, None] - p[None], axis=2)


def _square():
    return Polygon(CENTER + np.array([[-8, -6], [9, -6], [9, 7], [-8, 7]]))


def _area(warp, poly):
    return Polygon(warp(np.asarray(poly.exterior.coords))).area


@pytest.mark.parametrize("deg", [15, 30, 45])
def test_rotation_keeps_areas_and_distances(deg):
    w = _warp(Distortion("rotation", deg))
    p = _inner_points()
    np.testing.assert_allclose(_pairwise(w(p)), _pairwise(p), atol=1e-9)
    assert _area(w, _square()) == pytest.approx(_square().area)
    # the section turns by exactly the angle about the centre
    d0, d1 = p[0] - CENTER, w(p[:1])[0] - CENTER
    turn = np.arctan2(d1[1], d1[0]) - np.arctan2(d0[1], d0[0])
    assert abs(np.rad2deg(np.angle(np.exp(1j * turn)))) == pytest.approx(deg)


@pytest.mark.parametrize("s", [0.5, 2.0])
def test_scale_multiplies_areas_by_s_squared(s):
    w = _warp(Distortion("scale", s))
    assert _area(w, _square()) == pytest.approx(s * s * _square().area)
    p = _inner_points()
    np.testing.assert_allclose(_pairwise(w(p)), s * _pairwise(p), atol=1e-9)


@pytest.mark.parametrize("m", [1, 5, 7, 10])
def test_translation_moves_the_section_rigidly(m):
    w = _warp(Distortion("translation", m), seed=m)
    p = _inner_points()
    shift = w(p) - p
    np.testing.assert_allclose(np.linalg.norm(shift, axis=1), m)
    np.testing.assert_allclose(shift, shift[:1].repeat(len(p), 0), atol=1e-9)


def test_skew_homography_maps_known_points():
    pitch, axis, dist = np.deg2rad(30), 0.0, 150.0
    h = skew_homography(pitch, axis, dist)
    pts = np.array([[0.0, 0.0], [20.0, 0.0], [-15.0, 0.0], [0.0, 20.0], [0.0, -20.0], [10.0, 10.0]])
    out = apply_homography(h, pts)
    # centre and the pitch axis stay; across it, Y -> Y cos(p) / (1 + Y sin(p) / D)
    np.testing.assert_allclose(out[:3], pts[:3], atol=1e-12)
    for k in (3, 4, 5):
        x, y = pts[k]
        den = 1 + y * np.sin(pitch) / dist
        np.testing.assert_allclose(out[k], [x / den, y * np.cos(pitch) / den], atol=1e-12)
    # a homography maps lines to lines
    line = np.column_stack([np.linspace(-20, 20, 9), 0.3 * np.linspace(-20, 20, 9) + 4])
    q = apply_homography(h, line)
    cross = (q[1:, 0] - q[0, 0]) * (q[-1, 1] - q[0, 1]) - (q[1:, 1] - q[0, 1]) * (q[-1, 0] - q[0, 0])
    np.testing.assert_allclose(cross, 0.0, atol=1e-9)
    # with the pitch axis along y, world -x is the far side (local +Y) of the pitch frame
    h90 = skew_homography(pitch, np.pi / 2, dist)
    np.testing.assert_allclose(apply_homography(h90, np.array([[-20.0, 0.0]])), [[-20 * np.cos(pitch) / (1 + 20 * np.sin(pitch) / dist), 0.0]], atol=1e-12)


def test_skew_area_near_centre_shrinks_by_cos_pitch():
    w = _warp(Distortion("skew", 45))
    tiny = Polygon(CENTER + 0.01 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]))
    assert _area(w, tiny) / tiny.area == pytest.approx(np.cos(np.deg2rad(45)), rel=1e-3)


@pytest.mark.parametrize("d", TABLE1_CONDITIONS, ids=lambda d: d.name)
def test_warp_fades_out_and_never_folds(d):
    w = _warp(d, r_in=20.0, r_out=20.0 + max(40.0, 30.0))
    far = CENTER + np.array([[200.0, 0.0], [0.0, -71.0], [-50.5, 50.5]])
    np.testing.assert_allclose(w(far), far)
    # Jacobian determinant on a grid across the whole section stays positive.
    g = np.linspace(-75, 75, 61)
    xy = CENTER + np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    eps = 1e-4
    jx = (w(xy + [eps, 0]) - w(xy - [eps, 0])) / (2 * eps)
    jy = (w(xy + [0, eps]) - w(xy - [0, eps])) / (2 * eps)
    det = jx[:, 0] * jy[:, 1] - jx[:, 1] * jy[:, 0]
    assert det.min() > 0.05


def test_table1_and_parsing():
    assert [d.name for d in TABLE1_CONDITIONS] == [
        "rotation:15", "rotation:30", "rotation:45", "scale:0.5", "scale:2", "translation:1", "translation:5",
        "translation:7", "translation:10", "skew:15", "skew:30", "skew:45"]
    assert parse_distortions("none") == ()
    assert parse_distortions("rotation:15+translation:5") == (Distortion("rotation", 15), Distortion("translation", 5))
    for bad, msg in (("rotation:120", "outside"), ("scale:0", "outside"), ("twist:3", "unknown distortion"),
                     ("rotation", "KIND:AMOUNT"), ("skew:lots", "not a number")):
        with pytest.raises(ConfigError, match=msg):
            parse_distortions(bad)


def test_distorted_town_map_stays_valid_and_composes():
    omap = OverheadMap.from_world(make_town("suburban", 0))
    lm = "bridge-0"
    rot, warp = distort_map(omap, parse_distortions("rotation:30+scale:2"), [lm], np.random.default_rng(0))
    assert all(s.geometry.is_valid and s.geometry.area > 0 for s in rot.segments)
    deck = next(s for s in omap.segments if s.kind == "bridge_deck" and s.landmark == lm)
    assert rot.segments[deck.id].geometry.area == pytest.approx(4 * deck.geometry.area, rel=1e-6)
    assert rot.adjacency[deck.id] >= {n for n in omap.adjacency[deck.id] if omap.segments[n].landmark == lm}
    far = next(s for s in omap.segments if s.landmark == "building-8")
    assert rot.segments[far.id].geometry.equals_exact(far.geometry, 1e-9) or \
        rot.segments[far.id].geometry.symmetric_difference(far.geometry).area < 1e-6
    np.testing.assert_allclose(warp(np.array([omap.landmark_center(lm)])), [omap.landmark_center(lm)], atol=1e-9)
