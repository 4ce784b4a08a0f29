"""Obstacle geometry: signed distances, ray / closest points, validation."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from dmp_obstacle_avoidance.geometry.shapes import (Box, Cylinder, Ellipsoid, Sphere,
                                              obstacle_from_dict)

QUAT = Rotation.from_euler("xyz", [0.3, -0.5, 1.1]).as_quat()
finite = st.floats(-2.0, 2.0, allow_nan=False)
point = st.tuples(finite, finite, finite).map(np.array)


def shapes():
    c = np.array([0.5, 0.1, 0.4])
    return [Sphere(c, 0.1), Ellipsoid(c, [0.15, 0.08, 0.05], QUAT),
            Cylinder(c, 0.07, 0.3, QUAT), Box(c, [0.2, 0.1, 0.3], QUAT)]


@pytest.mark.parametrize("shape", shapes(), ids=lambda s: s.kind)
def test_signed_distance_inside_on_outside(shape):
    assert shape.signed_distance(shape.center) < 0
    surface = shape.surface_points(20)
    assert np.allclose(shape.signed_distance(surface), 0.0, atol=1e-9)
    # along each outward local axis, distance grows linearly outside the surface
    for w in np.eye(3):
        direction = shape.rotation @ w
        on = shape.ray_point(shape.center + direction)
        assert shape.signed_distance(on + 0.05 * direction) == pytest.approx(0.05, abs=1e-6)
        assert shape.signed_distance(on - 0.01 * direction) == pytest.approx(-0.01, abs=1e-6)


@pytest.mark.parametrize("shape", shapes(), ids=lambda s: s.kind)
@settings(max_examples=60, deadline=None)
@given(p=point)
def test_closest_point_is_on_surface_and_nearest(shape, p):
    closest = shape.closest_point(p)
    assert np.all(np.isfinite(closest))
    assert abs(shape.signed_distance(closest)) < 1e-6
    dist = abs(shape.signed_distance(p))
    assert np.linalg.norm(p - closest) == pytest.approx(dist, abs=1e-6)
    # no sampled surface point is nearer than the closest point
    samples = shape.surface_points(200)
    assert np.linalg.norm(samples - p, axis=1).min() >= dist - 1e-6


@pytest.mark.parametrize("shape", shapes(), ids=lambda s: s.kind)
@settings(max_examples=60, deadline=None)
@given(p=point)
def test_ray_point_lies_on_segment_to_centre(shape, p):
    q = shape.ray_point(p)
    assert abs(shape.signed_distance(q)) < 1e-6
    if np.linalg.norm(p - shape.center) > 1e-6:
        direction = (p - shape.center) / np.linalg.norm(p - shape.center)
        along = (q - shape.center) @ direction
        assert along > 0
        assert np.allclose(shape.center + along * direction, q, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(p=point)
def test_ray_and_closest_agree_on_spheres(p):
    sphere = Sphere([0.1, 0.2, 0.3], 0.2)
    if np.linalg.norm(p - sphere.center) > 1e-6:
        assert np.allclose(sphere.ray_point(p), sphere.closest_point(p), atol=1e-12)


def test_box_distance_in_rotated_pose_matches_local_formula():
    box = Box([0, 0, 0], [2.0, 1.0, 0.5], Rotation.from_euler("z", 90, degrees=True).as_quat())
    # rotated 90 deg about z: the 2 m edge now lies along world y
    assert box.signed_distance([0.0, 1.5, 0.0]) == pytest.approx(0.5)
    assert box.signed_distance([1.0, 0.0, 0.0]) == pytest.approx(0.5)
    assert box.signed_distance([0.0, 0.0, 0.0]) == pytest.approx(-0.25)
    corner = np.array([0.5, 1.0, 0.25])
    assert box.signed_distance(corner + [0.3, 0.4, 0.0]) == pytest.approx(0.5)


def test_cylinder_and_ellipsoid_analytic_distances():
    cyl = Cylinder([0, 0, 0], 0.1, 0.4)
    assert cyl.signed_distance([0.3, 0, 0]) == pytest.approx(0.2)
    assert cyl.signed_distance([0, 0, 0.5]) == pytest.approx(0.3)
    assert cyl.signed_distance([0.2, 0, 0.3]) == pytest.approx(np.hypot(0.1, 0.1))
    assert cyl.signed_distance([0.05, 0, 0]) == pytest.approx(-0.05)
    ell = Ellipsoid([0, 0, 0], [0.3, 0.2, 0.1])
    assert ell.signed_distance([0.5, 0, 0]) == pytest.approx(0.2)
    assert ell.signed_distance([0, 0, -0.25]) == pytest.approx(0.15)
    assert ell.signed_distance([0, 0, 0]) == pytest.approx(-0.1)


def test_surface_points_order_and_count():
    box = Box([0, 0, 0], [0.2, 0.4, 0.6])
    pts = box.surface_points(14)
    assert np.allclose(pts[:6], [[0.1, 0, 0], [-0.1, 0, 0], [0, 0.2, 0], [0, -0.2, 0], [0, 0, 0.3], [0, 0, -0.3]])
    assert np.allclose(np.abs(pts[6:14]), [0.1, 0.2, 0.3])  # corners
    assert box.cached_surface_points(6) is box.cached_surface_points(6)


@pytest.mark.parametrize("bad, match", [
    (lambda: Sphere([0, 0, np.nan], 0.1), "finite"),
    (lambda: Sphere([0, 0, 0], -0.1), "radius"),
    (lambda: Sphere([0, 0, 0], 0.0), "radius"),
    (lambda: Box([0, 0, 0], [0.1, 0.0, 0.1]), "size"),
    (lambda: Ellipsoid([0, 0, 0], [0.1, 0.1]), "3 finite numbers"),
    (lambda: Cylinder([0, 0, 0], 0.1, np.inf), "height"),
    (lambda: Box([0, 0, 0], [0.1] * 3, orientation=(0, 0, 0, 2)), "unit"),
    (lambda: Box([0, 0, 0], [0.1] * 3, orientation=(0, 0, 0, 0)), "zero"),
    (lambda: obstacle_from_dict({"shape": "torus"}), "unknown obstacle shape"),
    (lambda: obstacle_from_dict({"shape": "sphere", "center": [0, 0, 0], "radius": 1, "colour": 1}), "unknown keys"),
])
def test_constructors_validate(bad, match):
    with pytest.raises(ValueError, match=match):
        bad()


def test_from_dict_round_trip_and_motion():
    ob = obstacle_from_dict({"shape": "cylinder", "position": [1, 2, 3], "radius": 0.1,
                             "height": 0.5, "velocity": [0.1, 0, 0]})
    again = obstacle_from_dict(ob.to_dict())
    assert again.kind == "cylinder" and np.allclose(again.center, [1, 2, 3])
    assert np.allclose(ob.at_time(2.0).center, [1.2, 2, 3])


def test_quaternion_matrix_equals_scipy():
    from scipy.spatial.transform import Rotation
    from dmp_obstacle_avoidance.geometry.shapes import quaternion_matrix
    for q in Rotation.random(200, random_state=0).as_quat():
        np.testing.assert_allclose(quaternion_matrix(q), Rotation.from_quat(q).as_matrix(), rtol=0, atol=1e-14)


def test_rounded_is_the_shape_swept_by_a_ball():
    """``rounded(r)``: every point at distance r from the box is on the surface, corners too,
    where ``inflated(r)`` (a larger box, its corner 0.73 r beyond) still holds the point 0.42 r
    deep; the pose, the velocity and the rounding survive moving."""
    box = Box([0.5, 0.1, 0.4], [0.1, 0.06, 0.04], orientation=Rotation.random(random_state=4).as_quat())
    r = 0.05
    body = box.rounded(r)
    rng = np.random.default_rng(5)
    probes = box.to_world(rng.normal(size=(500, 3)) * 0.1)
    np.testing.assert_allclose(body.signed_distance(probes), box.signed_distance(probes) - r, atol=1e-12)
    corner = box.to_world(box.half + r * np.ones(3) / np.sqrt(3.0))
    assert body.signed_distance(corner) == pytest.approx(0.0, abs=1e-12)
    assert box.inflated(r).signed_distance(corner) == pytest.approx(-(1.0 - 1.0 / np.sqrt(3.0)) * r, abs=1e-12)
    np.testing.assert_allclose(body.closest_point(corner), box.to_world(box.half), atol=1e-12)
    assert body.bounding_radius == pytest.approx(box.bounding_radius + r)
    shifted = box.moved(velocity=[0.0, 0.1, 0.0]).rounded(r, center=[0.0, 0.0, 0.0])
    later = shifted.at_time(0.5).moved(orientation=[0.0, 0.0, 0.0, 1.0])
    assert later.rounding == r and np.allclose(later.center, [0.0, 0.05, 0.0])
    assert not box.same_as(body)
    with pytest.raises(ValueError, match="rounding"):
        box.rounded(-0.01)
