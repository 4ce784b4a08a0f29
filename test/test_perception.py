"""Obstacles from depth clouds: the voxel grid, the clusters, the shape fits, the tracks, the
self-filter on clouds the simulated camera renders of the real arm, and bad clouds."""
import numpy as np
import pytest

from dmp_obstacle_avoidance.arm.measured_arm import measured_arm
from dmp_obstacle_avoidance.arm.self_filter import ArmBody
from dmp_obstacle_avoidance.geometry.camera import DEFAULT_CAMERA_POSITION
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid, Sphere
from dmp_obstacle_avoidance.perception.cloud import voxel_downsample
from dmp_obstacle_avoidance.perception.clusters import euclidean_clusters
from dmp_obstacle_avoidance.perception.config import PointsConfig
from dmp_obstacle_avoidance.perception.pipeline import CloudObstacles
from dmp_obstacle_avoidance.perception.shape_fit import fit_obstacle
from dmp_obstacle_avoidance.perception.tracking import ClusterTracker

WORKSPACE = (np.array([-0.9, -0.9, 0.05]), np.array([0.9, 0.9, 1.2]))
CAMERA = np.array(DEFAULT_CAMERA_POSITION)


def visible_points(obstacle, n=4000, noise=0.002, seed=0):
    """Surface points of ``obstacle`` the default camera sees (facing it), with noise."""
    rng = np.random.default_rng(seed)
    r = obstacle.bounding_radius
    cube = obstacle.center + (rng.random((100 * n, 3)) - 0.5) * 2.0 * r
    shell = cube[np.abs(obstacle.signed_distance(cube)) < 0.002][:n]   # evenly over the surface
    surface = obstacle.closest_point(shell)
    # a point is seen when the ray from the camera reaches it before the body: test a step towards the camera
    towards = CAMERA - surface
    towards /= np.linalg.norm(towards, axis=1, keepdims=True)
    seen = obstacle.signed_distance(surface + 0.02 * towards) > 0.005  # a convex body: facing the camera
    return surface[seen] + rng.normal(size=(int(seen.sum()), 3)) * noise


def test_the_voxel_grid_keeps_one_mean_point_per_occupied_voxel():
    rng = np.random.default_rng(1)
    points = rng.random((3000, 3)) * 0.3
    grid = voxel_downsample(points, 0.05)
    cells = {}
    for p in points:
        cells.setdefault(tuple(np.floor(p / 0.05).astype(int)), []).append(p)
    expected = sorted(tuple(np.round(np.mean(v, axis=0), 9)) for v in cells.values())
    assert sorted(tuple(np.round(p, 9)) for p in grid) == expected
    assert voxel_downsample(np.zeros((0, 3)), 0.01).shape == (0, 3)


def test_euclidean_clusters_split_apart_blobs_and_drop_specks():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(200, 3)) * 0.01
    b = rng.normal(size=(100, 3)) * 0.01 + [0.3, 0.0, 0.0]
    speck = np.array([[0.0, 0.5, 0.0], [0.0, 0.505, 0.0]])
    clusters = euclidean_clusters(np.vstack([a, b, speck]), tolerance=0.02, min_points=5)
    assert [len(c) for c in clusters] == [200, 100]
    assert set(clusters[0]) == set(range(200))
    assert euclidean_clusters(np.zeros((0, 3)), 0.02) == []


@pytest.mark.parametrize("obstacle, family", [
    (Sphere([0.55, 0.02, 0.44], 0.06), "sphere"),
    (Cylinder([0.57, 0.0, 0.45], 0.04, 0.35), "cylinder"),
    (Box([0.55, 0.02, 0.43], [0.10, 0.10, 0.10], orientation=[0.0, 0.0, 0.258819, 0.965926]), "box"),
    (Ellipsoid([0.55, 0.0, 0.43], [0.08, 0.05, 0.06]), "ellipsoid"),
])
def test_a_shape_is_fitted_to_the_side_the_camera_sees(obstacle, family):
    points = visible_points(obstacle)
    view = obstacle.center - CAMERA
    fit = fit_obstacle(points, view / np.linalg.norm(view), inflation=0.005)
    assert fit.family == family
    assert np.linalg.norm(fit.obstacle.center - obstacle.center) < 0.006
    # the whole true body, the unseen side too, is inside the fitted one, which is at most 2 cm wider
    rng = np.random.default_rng(3)
    d = rng.normal(size=(3000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    around = obstacle.center + d * (obstacle.bounding_radius + 0.1) * rng.random((3000, 1))
    true_distance = obstacle.signed_distance(around)
    near = (true_distance > 0.0) & (true_distance < 0.1)
    error = fit.obstacle.signed_distance(around[near]) - true_distance[near]
    assert error.max() < 0.002 and error.min() > -0.02


def test_tracks_keep_their_key_estimate_velocity_and_end_after_the_timeout():
    fits = []

    def fit(points):
        fits.append(len(points))
        return fit_obstacle(points, None, 0.005)
    tracker = ClusterTracker(gate=0.15, timeout=0.5)
    velocity = np.array([-0.15, 0.0, 0.0])
    keys = set()
    for k in range(15):
        t = k / 15.0
        sphere = Sphere(np.array([0.75, 0.05, 0.45]) + velocity * t, 0.05)
        (track,) = tracker.update([visible_points(sphere, seed=k)], t, fit)
        keys.add(track.key)
    assert keys == {0} and len(fits) >= 13  # a moving one is fitted every frame once it is seen to move
    assert np.allclose(track.obstacle.velocity, velocity, atol=0.03)
    assert np.linalg.norm(track.obstacle.center - sphere.center) < 0.01
    # a static one: its jitter reads no motion, and the shape it was seen with holds it (no refit)
    static, fits[:] = ClusterTracker(), []
    sphere = Sphere([0.5, 0.0, 0.4], 0.05)
    tracks = [static.update([visible_points(sphere, seed=s)], s / 15.0, fit)[0] for s in range(6)]
    assert not tracks[-1].obstacle.velocity.any() and len(fits) < 6
    assert len({id(t.obstacle) for t in tracks[2:]}) == 1
    # half of it hidden (behind the arm): still the whole sphere
    points = visible_points(sphere, seed=9)
    (half,) = static.update([points[points[:, 1] > sphere.center[1]]], 6 / 15.0, fit)
    assert half.obstacle is tracks[-1].obstacle
    # unseen: it lives on for the timeout, then ends
    assert static.update([], 0.8, fit) == [] and static.tracks
    static.update([], 1.0, fit)
    assert not static.tracks


def pipeline(self_filter=True):
    body = ArmBody(measured_arm()) if self_filter else None
    return CloudObstacles(PointsConfig(), WORKSPACE, body), body


def test_bad_clouds_give_an_empty_or_thinned_result_never_a_crash():
    cloud, _ = pipeline(self_filter=False)
    for points in (np.zeros((0, 3)), np.full((120, 160, 3), np.nan), np.full((50, 3), np.inf)):
        result = cloud.process(points, 0.0)
        assert result.obstacles == {} and result.counts["finite"] == 0
    sphere = Sphere([0.55, 0.0, 0.44], 0.06)
    points = np.resize(visible_points(sphere), (10 * 160 * 120, 3))   # 10x a 160 x 120 camera's points
    result = cloud.process(points, 1.0, in_world=True)
    assert result.warning and "points_max" in result.warning
    (ob,) = result.obstacles.values()
    assert np.linalg.norm(ob.center - sphere.center) < 0.01


@pytest.fixture(scope="module")
def camera_world():
    from dmp_obstacle_avoidance.sim.depth_camera import DepthCamera, DepthCameraConfig
    from dmp_obstacle_avoidance.sim.simulator import ArmSimulator, SimConfig
    sim = ArmSimulator(SimConfig())
    yield sim, DepthCamera(sim.world.client), DepthCamera(sim.world.client, DepthCameraConfig(noise=0.0, dropout=0.0))
    sim.close()


def test_the_rendered_depth_lies_on_the_bodies_with_the_documented_noise(camera_world):
    sim, noisy, exact = camera_world
    sphere = Sphere([0.55, 0.02, 0.44], 0.06)
    sim.set_obstacles({"s": sphere})
    try:
        points = exact.points().reshape(-1, 3).astype(float)
        world = points[np.isfinite(points).all(axis=1)] @ exact.rotation.T + exact.translation
        residual = sphere.signed_distance(world[np.abs(sphere.signed_distance(world)) < 0.03])
        assert len(residual) > 50
        # the renderer draws a polygon inscribed in the sphere: its facets lie up to ~5 mm inside
        assert np.median(np.abs(residual)) < 0.006
        # the noise: sigma = noise * z along the view, the same scene rendered twice
        z_exact, z_noisy = exact.depth(), noisy.depth()
        both = np.isfinite(z_exact) & np.isfinite(z_noisy)
        ratio = (z_noisy[both] - z_exact[both]) / (noisy.config.noise * z_exact[both])
        assert abs(ratio.mean()) < 0.1 and 0.9 < ratio.std() < 1.1
        # no return: the background, and the 2 % dropout drawn each frame
        dropped = np.isnan(z_noisy[np.isfinite(z_exact)]).mean()
        assert 0.01 < dropped < 0.03
    finally:
        sim.set_obstacles({})


def test_the_camera_process_renders_the_posture_and_obstacles_it_is_sent_as_the_simulators_world_does():
    """``CameraProcess`` (the simulator's camera in a process of its own): the frame of a posture
    and an obstacle equals the same camera's in the simulator's own world, point for point (the
    same seeded noise), with the stamp it was asked for; while a frame renders, the next request
    is refused and counted; a closed renderer's process is gone."""
    import time
    from dmp_obstacle_avoidance.sim.camera_process import CameraProcess
    from dmp_obstacle_avoidance.sim.depth_camera import DepthCamera, DepthCameraConfig
    from dmp_obstacle_avoidance.sim.simulator import ArmSimulator, SimConfig
    sim = ArmSimulator(SimConfig())
    try:
        q = sim.world.joint_state()[0] + np.array([0.3, 0.2, -0.1, -0.3, 0.2, 0.1, 0.0])
        box = Box([0.5, 0.15, 0.35], [0.1, 0.08, 0.12])
        sim.world.reset(q)
        sim.set_obstacles({("scene", 0): box})
        local = DepthCamera(sim.world.client, DepthCameraConfig()).points().reshape(-1, 3)
        local = local[np.isfinite(local).all(axis=1)]
        renderer = CameraProcess(DepthCameraConfig(), sim.world.joint_state()[0])
        try:
            assert renderer.request(q, {("scene", 0): box}, 12.5)
            assert not renderer.request(q, {}, 13.0) and renderer.dropped == 1
            def next_frame():
                deadline = time.monotonic() + 60.0
                while (got := renderer.poll()) is None and time.monotonic() < deadline:
                    time.sleep(0.002)
                assert got is not None, "no frame within 60 s"
                return got
            stamp, points = next_frame()
            assert stamp == 12.5 and points.dtype == np.float32
            assert points.shape == local.shape and np.array_equal(points, local)
            assert renderer.request(q, {}, 13.0)  # the next frame: the box gone, fewer returns
            assert len(next_frame()[1]) < len(points)
        finally:
            renderer.close()
        assert not renderer.alive
    finally:
        sim.close()


@pytest.mark.parametrize("target", [[0.55, -0.30, 0.45], [0.50, 0.0, 0.62], [0.55, 0.30, 0.45], [0.40, -0.2, 0.30]])
def test_a_cloud_of_the_arm_alone_gives_no_obstacle_after_the_self_filter(camera_world, target):
    sim, camera, _ = camera_world
    sim.set_obstacles({})
    sim.place_at(target)
    q, _ = sim.world.joint_state()
    filtered, body = pipeline()
    body.record(q, 1.0)
    result = filtered.process(camera.points(), 1.0)
    assert result.counts["voxels"] > 300          # the arm is in view
    assert result.obstacles == {}, result.counts  # the false obstacles it would make: none
    unfiltered, _ = pipeline(self_filter=False)
    assert len(unfiltered.process(camera.points(), 1.0).obstacles) >= 1  # without the filter: the arm is one


def test_without_a_posture_near_the_clouds_stamp_the_cloud_is_refused(camera_world):
    """Before the first joint states (or with stale ones) the arm's own points would become
    obstacles: the cloud is refused whole, with the reason, and nothing is tracked."""
    sim, camera, _ = camera_world
    sim.set_obstacles({})
    sim.place_at([0.55, -0.30, 0.45])
    q, _ = sim.world.joint_state()
    cloud, body = pipeline()
    points = camera.points()
    result = cloud.process(points, 5.0)
    assert result.refused and "no joint_states yet" in result.warning and result.obstacles == {}
    body.record(q, 4.0)  # a second before the cloud: stale
    result = cloud.process(points, 5.0)
    assert result.refused and "-1.000 s" in result.warning and not cloud.tracker.tracks
    body.record(q, 4.95)
    result = cloud.process(points, 5.0)
    assert not result.refused and result.obstacles == {}


def test_markers_and_clouds_together_each_keep_their_own():
    """Both inputs on: a marker's obstacle and a cloud's cluster stand side by side, and a marker
    DELETEALL (of every namespace, or of one) takes the markers' alone."""
    from dmp_obstacle_avoidance.arm.defaults import DEFAULT_Q
    from dmp_obstacle_avoidance.control.controller import ReactiveController
    from dmp_obstacle_avoidance.perception.tracking import ClusterKey
    controller = ReactiveController()
    controller.enable_points(PointsConfig())
    names = [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
    assert controller.update_joint_state(names, DEFAULT_Q, 1.0) is None
    seen = Sphere([0.5, -0.3, 0.4], 0.05)
    result, refused = controller.update_points(visible_points(seen), 1.0, now=1.0, in_world=True)
    assert refused == [] and list(controller.cloud_clusters()) == [ClusterKey(0)]
    controller.upsert_obstacle(("scene", 0), Sphere([0.5, 0.3, 0.4], 0.05), 1.0)
    assert len(controller.registry) == 2
    controller.clear_obstacles("scene")
    assert list(controller.registry.as_dict()) == [ClusterKey(0)]
    controller.upsert_obstacle(("scene", 0), Sphere([0.5, 0.3, 0.4], 0.05), 1.0)
    controller.clear_obstacles(None)
    assert list(controller.registry.as_dict()) == [ClusterKey(0)]
    # the cluster goes once its track ends (points_timeout after it was last seen)
    controller.update_points(np.zeros((0, 3)), 1.0 + PointsConfig().points_timeout + 0.1, now=2.0)
    assert controller.cloud_clusters() == {}
