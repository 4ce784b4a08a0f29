"""Marker <-> obstacle conversion and the obstacle registry."""
import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from visualization_msgs.msg import Marker, MarkerArray

from dmp_obstacle_avoidance.geometry.registry import ObstacleRegistry
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid, Sphere
from dmp_obstacle_avoidance.ros.conversions import apply_marker_array, marker_to_obstacle
from dmp_obstacle_avoidance.ros.conversions import obstacle_to_marker


def marker(kind, scale, ns="scene", mid=0, frame="world", action=Marker.ADD, lifetime=0.0, x=0.5):
    m = Marker()
    m.header.frame_id = frame
    m.ns, m.id, m.type, m.action = ns, mid, kind, action
    m.pose.position.x = x
    m.scale.x, m.scale.y, m.scale.z = scale
    m.lifetime = Duration(sec=int(lifetime), nanosec=int((lifetime % 1) * 1e9))
    return m  # orientation left all-zero: taken as identity, as RViz does


def test_marker_types_map_to_shapes_and_back():
    assert isinstance(marker_to_obstacle(marker(Marker.SPHERE, (0.2, 0.2, 0.2))), Sphere)
    ell = marker_to_obstacle(marker(Marker.SPHERE, (0.2, 0.4, 0.1)))
    assert isinstance(ell, Ellipsoid) and np.allclose(ell.semi_axes, [0.1, 0.2, 0.05])
    cyl = marker_to_obstacle(marker(Marker.CYLINDER, (0.2, 0.2, 0.5)))
    assert isinstance(cyl, Cylinder) and cyl.radius == pytest.approx(0.1) and cyl.height == pytest.approx(0.5)
    box = marker_to_obstacle(marker(Marker.CUBE, (0.1, 0.2, 0.3)))
    assert isinstance(box, Box) and np.allclose(box.size, [0.1, 0.2, 0.3])
    for ob in (ell, cyl, box):
        again = marker_to_obstacle(obstacle_to_marker(ob, "n", 1))
        assert type(again) is type(ob) and np.allclose(again.center, ob.center)


@pytest.mark.parametrize("bad, reason", [
    (marker(Marker.SPHERE, (0.0, 0.1, 0.1)), "scale must be > 0"),
    (marker(Marker.SPHERE, (-0.1, 0.1, 0.1)), "scale must be > 0"),
    (marker(Marker.SPHERE, (float("nan"), 0.1, 0.1)), "not finite"),
    (marker(Marker.ARROW, (0.1, 0.1, 0.1)), "not SPHERE"),
    (marker(Marker.CUBE, (0.1, 0.1, 0.1), frame="base"), "frame"),
])
def test_bad_markers_are_refused_with_reason(bad, reason):
    with pytest.raises(ValueError, match=reason):
        marker_to_obstacle(bad)


def test_registry_actions_lifetime_and_timeout():
    reg = ObstacleRegistry()
    msg = MarkerArray(markers=[marker(Marker.SPHERE, (0.1,) * 3, mid=1),
                               marker(Marker.CUBE, (0.1,) * 3, mid=2, lifetime=0.5),
                               marker(Marker.CUBE, (0.1,) * 3, ns="other", mid=1),
                               marker(Marker.SPHERE, (0.0,) * 3, mid=3)])
    problems = apply_marker_array(reg, msg, now=0.0)
    assert len(problems) == 1 and len(reg) == 3  # the bad one is skipped, the rest kept
    assert reg.prune(0.4) is False and reg.prune(0.6) is True
    assert set(reg.as_dict()) == {("scene", 1), ("other", 1)}
    apply_marker_array(reg, MarkerArray(markers=[marker(Marker.SPHERE, (0.1,) * 3, ns="other",
                                                        action=Marker.DELETEALL)]), now=1.0)
    assert set(reg.as_dict()) == {("scene", 1)}
    apply_marker_array(reg, MarkerArray(markers=[marker(Marker.SPHERE, (0.1,) * 3, mid=1, action=Marker.DELETE)]), 1.0)
    assert len(reg) == 0
    streaming = ObstacleRegistry(timeout=0.2)
    streaming.upsert("a", Sphere([0, 0, 0], 0.1), now=0.0)
    assert streaming.prune(0.1) is False and streaming.prune(0.3) is True


def test_registry_estimates_velocity_and_ignores_jumps():
    reg = ObstacleRegistry(estimate_velocity=True, velocity_smoothing=0.0, max_speed=2.0)
    reg.upsert("a", Sphere([0.0, 0, 0], 0.1), now=0.0)
    reg.upsert("a", Sphere([0.1, 0, 0], 0.1), now=0.1)
    assert np.allclose(reg.obstacles()[0].velocity, [1.0, 0, 0])
    reg.upsert("a", Sphere([5.0, 0, 0], 0.1), now=0.2)  # teleport: not a velocity
    assert np.allclose(reg.obstacles()[0].velocity, 0)


def test_a_moving_obstacle_is_carried_at_its_velocity_between_messages():
    """``predict``: a moving entry not heard of for a period is where its velocity has carried it
    (at most the horizon ahead), again every period; a static one stays; a new message replaces
    the carried pose; period 0 is off."""
    reg = ObstacleRegistry()
    reg.upsert("moving", Sphere([0.5, 0.0, 0.4], 0.05, velocity=[-0.15, 0.0, 0.0]), 1.0)
    reg.upsert("static", Box([0.3, 0.3, 0.3], [0.1, 0.1, 0.1]), 1.0)
    version = reg.version
    assert not reg.predict(1.01, 0.02, 0.3) and reg.version == version  # not a period old yet
    assert reg.predict(1.05, 0.02, 0.3) and reg.version == version + 1
    moved = reg.as_dict()
    assert np.allclose(moved["moving"].center, [0.5 - 0.15 * 0.05, 0.0, 0.4])
    assert np.allclose(moved["moving"].velocity, [-0.15, 0.0, 0.0]) and moved["static"] is reg.obstacles()[1]
    assert not reg.predict(1.06, 0.02, 0.3)  # within the period of the last carry
    reg.predict(3.0, 0.02, 0.3)  # an old message: carried no farther than the horizon
    assert np.allclose(reg.as_dict()["moving"].center, [0.5 - 0.15 * 0.3, 0.0, 0.4])
    reg.upsert("moving", Sphere([0.4, 0.0, 0.4], 0.05, velocity=[-0.15, 0.0, 0.0]), 3.0)
    assert np.allclose(reg.as_dict()["moving"].center, [0.4, 0.0, 0.4])
    assert not reg.predict(3.5, 0.0, 0.3) and np.allclose(reg.as_dict()["moving"].center, [0.4, 0.0, 0.4])


def test_a_re_sent_unchanged_marker_rebuilds_nothing_and_a_changed_one_does():
    from types import SimpleNamespace as NS
    from dmp_obstacle_avoidance.ros.conversions import apply_marker_array
    from dmp_obstacle_avoidance.geometry.registry import ObstacleRegistry

    def marker(x):
        return NS(ns="scene", id=1, type=2, action=0, header=NS(frame_id="world"),
                  pose=NS(position=NS(x=x, y=0.0, z=0.5), orientation=NS(x=0.0, y=0.0, z=0.0, w=1.0)),
                  scale=NS(x=0.1, y=0.1, z=0.1), lifetime=NS(sec=1, nanosec=0))

    registry = ObstacleRegistry(estimate_velocity=True)
    apply_marker_array(registry, NS(markers=[marker(0.5)]), 0.0)
    first, version = registry.obstacles()[0], registry.version
    for k in range(1, 4):  # a static scene re-sent: the same object, the same version, a fresh lifetime
        assert apply_marker_array(registry, NS(markers=[marker(0.5)]), 0.9 * k) == []
        assert registry.version == version and registry.obstacles()[0] is first
    assert not registry.prune(3.0)  # refreshed at 2.7 s with a 1 s lifetime: still there
    apply_marker_array(registry, NS(markers=[marker(0.52)]), 3.0)  # moved: rebuilt, with a velocity
    assert registry.version == version + 1 and registry.obstacles()[0].velocity[0] > 0
    apply_marker_array(registry, NS(markers=[marker(0.52)]), 3.1)  # same pose again: the velocity decays
    assert registry.version == version + 2
    assert 0 < registry.obstacles()[0].velocity[0] < 0.1
