"""DMP core acceptance (thesis eq. 3.1-3.4)."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from dmp_obstacle_avoidance.dmp import DMP, derivatives


def resample(t_src, y_src, t_dst):
    return np.column_stack([np.interp(t_dst, t_src, y_src[:, j]) for j in range(y_src.shape[1])])


def test_defaults_follow_design():
    dmp = DMP(n_dims=3, n_basis=50)
    assert dmp.alpha_z == 25.0 and dmp.beta_z == 25.0 / 4 and dmp.alpha_x == pytest.approx(25.0 / 3)
    assert dmp.weights.shape == (3, 50)
    # centres equally spaced in time: log(c) is linear
    assert np.allclose(np.diff(np.log(dmp.centers)), np.diff(np.log(dmp.centers))[0])


def test_reproduces_bump_demo(bump_demo):
    t, y = bump_demo
    dmp = DMP(n_dims=3, n_basis=50).fit(t, y)
    traj = dmp.rollout(dt=0.001)
    amplitude = np.linalg.norm(y[-1] - y[0])
    rmse = np.sqrt(np.mean(np.sum((traj.y - resample(t, y, traj.t)) ** 2, axis=1)))
    assert rmse < 0.005 * amplitude
    assert np.linalg.norm(traj.y[-1] - y[-1]) < 1e-3
    # the forcing term really matters: without it the bump is lost
    flat = DMP(n_dims=3, n_basis=50)
    flat.y0, flat.goal, flat.tau = y[0], y[-1], 1.0
    rmse_flat = np.sqrt(np.mean(np.sum((flat.rollout().y - resample(t, y, traj.t)) ** 2, axis=1)))
    assert rmse_flat > 10 * rmse


def test_temporal_scaling(bump_demo):
    t, y = bump_demo
    dmp = DMP().fit(t, y)
    base = dmp.rollout(dt=0.001)
    slow = dmp.rollout(dt=0.001, tau=2.0)
    amplitude = np.linalg.norm(y[-1] - y[0])
    assert slow.t[-1] == pytest.approx(2.0)
    assert cKDTree(base.y).query(slow.y)[0].max() < 0.005 * amplitude
    # half-way in time is half-way along the path
    assert np.linalg.norm(slow.y[1000] - base.y[500]) < 0.005 * amplitude


def test_time_scale_slows_a_running_movement_as_a_longer_tau(bump_demo):
    """``DMPState.time_scale`` (the barrier's slow-down) integrates with ``tau * time_scale``: half-way
    through, switching it to 2 continues exactly as a movement of twice the tau from that state, with
    the velocity continuous (``z = tau ydot`` is formed from the state)."""
    from dmp_obstacle_avoidance.dmp.temporal_coupling import slowed_time_scale
    t, y = bump_demo
    dmp = DMP().fit(t, y)
    scaled, longer = dmp.start(), None
    for k in range(1000):
        if k == 500:
            longer = scaled.copy()
            longer.tau, scaled.time_scale = 2.0 * scaled.tau, 2.0
            velocity = scaled.yd.copy()
        dmp.step(scaled, 0.001)
        if longer is not None:
            dmp.step(longer, 0.001)
            if k == 500:
                assert np.linalg.norm(scaled.yd - velocity) < 0.01 * np.linalg.norm(velocity)
    assert np.array_equal(scaled.y, longer.y) and scaled.x == longer.x
    assert slowed_time_scale(1.3, 6.0, 2.0, 5.0, 0.1, 0.001) == 2.0      # a correction past the full one
    assert slowed_time_scale(1.0, 2.5, 2.0, 5.0, 0.1, 0.001) == 1.5      # half of it: half the slow-down
    assert slowed_time_scale(1.0, 0.1, 2.0, 0.0, 0.1, 0.001) == 2.0      # full_correction 0: any change
    assert slowed_time_scale(1.9, 2.5, 2.0, 5.0, 0.1, 0.001) > 1.89      # never faster than the decay
    assert slowed_time_scale(2.0, 0.0, 2.0, 5.0, 0.1, 0.1) == pytest.approx(1.0 + np.exp(-1.0))


def test_spatial_generalisation_and_zero_length(bump_demo):
    t, y = bump_demo
    dmp = DMP().fit(t, y)
    new_start, new_goal = np.array([0.1, 0.2, 0.3]), np.array([-0.3, 0.5, 0.2])
    traj = dmp.rollout(y0=new_start, goal=new_goal, duration=2.0)
    assert np.linalg.norm(traj.y[-1] - new_goal) < 1e-3
    still = dmp.rollout(y0=new_goal, goal=new_goal, duration=1.5)
    assert np.all(np.isfinite(still.y)) and np.all(np.isfinite(still.ydd))
    assert np.linalg.norm(still.y[-1] - new_goal) < 1e-3
    scaled = DMP(amplitude_scaling=True).fit(t, y)
    same = scaled.rollout(y0=new_goal, goal=new_goal)
    assert np.all(np.isfinite(same.y)) and np.allclose(same.y, new_goal)


def test_step_equals_rollout(bump_demo):
    t, y = bump_demo
    dmp = DMP().fit(t, y)
    push = lambda tt, yy, yd: np.array([0.0, 0.0, 5.0 * np.sin(3 * tt)])
    traj = dmp.rollout(dt=0.001, coupling=push)
    state = dmp.start()
    ys = [state.y.copy()]
    for _ in range(len(traj.t) - 1):
        dmp.step(state, 0.001, push(state.t, state.y, state.yd))
        ys.append(state.y.copy())
    assert np.max(np.abs(np.array(ys) - traj.y)) < 1e-9


def test_coupling_term_enters_transformation_system(bump_demo):
    t, y = bump_demo
    dmp = DMP().fit(t, y)
    state = dmp.start()
    plain = dmp.step(state.copy(), 0.001)
    pushed = dmp.step(state.copy(), 0.001, np.array([0.0, 0.0, 10.0]))
    # tau^2 ydd gains exactly C_t (eq. 3.1, tau = 1 s)
    assert pushed.ydd - plain.ydd == pytest.approx([0.0, 0.0, 10.0])


def test_amplitude_scaling_mirrors_shape(bump_demo):
    t, y = bump_demo
    dmp = DMP(amplitude_scaling=True).fit(t, y)
    y0, goal = y[0], y[-1]
    far = dmp.rollout(y0=y0, goal=y0 + 2 * (goal - y0))
    near = dmp.rollout(y0=y0, goal=goal)
    # along y (the main axis) the doubled movement is the scaled original
    assert np.allclose(far.y[:, 1] - y0[1], 2 * (near.y[:, 1] - y0[1]), atol=1e-6)


def test_retarget_is_smooth(bump_demo):
    t, y = bump_demo
    dmp = DMP().fit(t, y)
    state = dmp.start()
    accelerations, positions = [], []
    for i in range(3000):
        if i == 400:
            dmp.retarget(state, y[-1] + np.array([0.0, 0.1, -0.1]))
        dmp.step(state, 0.001)
        accelerations.append(state.ydd.copy())
        positions.append(state.y.copy())
    jumps = np.abs(np.diff(np.array(accelerations), axis=0)).max(axis=1)
    # m/s^2 per ms: no step in acceleration at the goal change (tick 0 is the
    # DMP's own start, where the attractor first acts)
    assert jumps[380:].max() < 0.5
    assert jumps[400:410].max() < 3 * jumps[380:399].max()
    assert np.linalg.norm(positions[-1] - (y[-1] + np.array([0.0, 0.1, -0.1]))) < 1e-3


def test_phase_stopping_waits_for_lagging_arm(bump_demo):
    t, y = bump_demo
    dmp = DMP(alpha_phase=1e4).fit(t, y)
    free, held = dmp.start(), dmp.start()
    for _ in range(300):
        dmp.step(free, 0.001)
        dmp.step(held, 0.001, y_measured=held.y0)  # the arm is stuck at the start
    assert held.x > 3 * free.x
    assert np.linalg.norm(held.y - held.y0) < np.linalg.norm(free.y - free.y0)


def test_fit_many_and_serialisation(bump_demo):
    t, y = bump_demo
    dmp = DMP().fit_many([(t, y), (2 * t, y)])
    assert dmp.tau == pytest.approx(1.5)
    clone = DMP.from_dict(dmp.to_dict())
    assert np.allclose(clone.rollout().y, dmp.rollout().y, rtol=0, atol=1e-12)
    bad = dmp.to_dict()
    bad["weights"] = np.zeros((2, 2))
    with pytest.raises(ValueError, match="weights"):
        DMP.from_dict(bad)
    del bad["weights"]
    with pytest.raises(ValueError, match="missing"):
        DMP.from_dict(bad)


def test_rejects_bad_demos():
    t = np.linspace(0, 1, 100)
    y = np.zeros((100, 3))
    y[5, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        DMP().fit(t, y)
    with pytest.raises(ValueError, match="increasing"):
        derivatives(t[::-1], np.zeros((100, 3)))


def test_derivatives_on_irregular_samples():
    rng = np.random.default_rng(0)
    t = np.sort(np.concatenate([[0.0, 2.0], rng.uniform(0, 2, 400)]))
    y = np.column_stack([np.sin(t), t ** 2, np.zeros_like(t)])
    _, yd, ydd = derivatives(t, y)
    inner = (t > 0.2) & (t < 1.8)
    assert np.max(np.abs(yd[inner, 0] - np.cos(t[inner]))) < 0.02
    assert np.max(np.abs(ydd[inner, 1] - 2.0)) < 0.1
