"""The neural coupling term (coupling.neural): its structure, its file, its learning, and
the refusals of model files and demonstration sets."""
import numpy as np
import pytest

from dmp_obstacle_avoidance.control.coupling_factory import CouplingParameters, build_coupling
from dmp_obstacle_avoidance.coupling import CouplingModel
from dmp_obstacle_avoidance.coupling.model_files import ModelFileError, default_model_path, load_model_file
from dmp_obstacle_avoidance.coupling.neural import (N_INPUTS, N_OUTPUTS, Network, NeuralConfig, NeuralCouplingModel,
                                                    obstacle_inputs)
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid, Sphere, fibonacci_directions
from dmp_obstacle_avoidance.learning.demonstrations import DemonstrationError, DemoSet, load_demo_set


def random_model(seed=0, curvature_max=40.0, hidden=(16, 8)):
    rng = np.random.default_rng(seed)
    sizes = [N_INPUTS, *hidden, N_OUTPUTS]
    network = Network([rng.normal(size=(a, b)) for a, b in zip(sizes[:-1], sizes[1:])],
                      [rng.normal(size=b) * 5.0 for b in sizes[1:]], np.zeros(N_INPUTS), np.full(N_INPUTS, 0.1))
    return NeuralCouplingModel(NeuralConfig(hidden=list(hidden), curvature_max=curvature_max), network)


def test_support_is_the_farthest_surface_point_along_a_direction():
    rot = [0.2, -0.3, 0.1, 0.927]
    rot = np.array(rot) / np.linalg.norm(rot)
    shapes = [Sphere([0.1, 0.2, 0.3], 0.05), Ellipsoid([0, 0, 0], [0.02, 0.07, 0.04], rot),
              Box([0.3, 0, 0], [0.04, 0.1, 0.06], rot), Cylinder([0, 0.1, 0], 0.03, 0.2, rot),
              Sphere([0, 0, 0], 0.02).rounded(0.01)]
    directions = fibonacci_directions(200)
    dense = fibonacci_directions(20000)
    for ob in shapes:
        surface = ob.to_world(dense * ob._ray_length(dense)[:, None])
        sampled = ((surface - ob.center) @ directions.T).max(axis=0) + ob.rounding
        exact = ob.support(directions)
        assert np.all(exact >= sampled - 1e-12), ob.kind         # no surface point beyond it
        assert np.all(exact - sampled < 2e-3), ob.kind            # and the dense samples reach it


def test_structure_zero_at_rest_far_away_and_on_the_goal_bounded_and_orthogonal_when_asked():
    model = random_model(curvature_max=7.0)
    ob = Box([0.5, 0.0, 0.5], [0.1, 0.08, 0.06])
    y = np.array([0.4, 0.0, 0.52])
    assert np.all(model.raw(y, np.zeros(3), [ob], goal=[0.7, 0, 0.5], tau=2.0) == 0.0)       # at rest
    far = y + [0.0, 0.0, model.config.influence + 0.1]
    assert np.all(model.raw(far, [0.3, 0, 0], [ob], goal=[0.7, 0, 0.5], tau=2.0) == 0.0)     # beyond influence
    assert np.all(model.raw(y, [0.3, 0, 0], [ob], goal=[0.5, 0.0, 0.5], tau=2.0) == 0.0)     # obstacle on goal
    rng = np.random.default_rng(1)
    for _ in range(200):
        yd = rng.normal(size=3) * 0.5
        tau = rng.uniform(0.5, 3.0)
        c = model.raw(y + rng.normal(size=3) * 0.05, yd, [ob], goal=[0.9, 0.2, 0.4], tau=tau)
        bound = (tau * np.linalg.norm(yd)) ** 2 * 7.0 * np.sqrt(3.0)
        assert np.all(np.isfinite(c)) and np.linalg.norm(c) <= bound + 1e-9
        filtered = model.safety.__class__(max_norm=0.0, project_orthogonal=True).apply(c, yd)[0]
        assert abs(filtered @ yd) <= 1e-9 * max(1.0, np.linalg.norm(c) * np.linalg.norm(yd))


def test_inputs_are_in_the_motion_frame():
    """The same scene turned about the vertical gives the same inputs (the frame keeps gravity)."""
    config = NeuralConfig()
    ob = Cylinder([0.5, 0.0, 0.5], 0.03, 0.2)
    y, yd, goal = np.array([[0.3, 0.02, 0.45]]), np.array([[0.3, 0.0, 0.05]]), np.array([0.8, 0.0, 0.5])
    a = obstacle_inputs(config, y, yd, ob, goal, 1.5)[0]
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    quat = [0.0, 0.0, np.sin(0.35), np.cos(0.35)]
    turned = Cylinder(R @ ob.center, 0.03, 0.2, quat)
    b = obstacle_inputs(config, y @ R.T, yd @ R.T, turned, R @ goal, 1.5)[0]
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_model_file_round_trip_and_family_refusals(tmp_path):
    from dmp_obstacle_avoidance.dmp import DMP
    model = random_model()
    dmp = DMP(n_dims=3, n_basis=10)
    path = model.save(tmp_path / "neural.npz", dmp=dmp, metadata={"note": "test"})
    _, loaded = load_model_file(path)
    assert isinstance(loaded, NeuralCouplingModel) and loaded.metadata["note"] == "test"
    y, yd, ob = np.array([0.4, 0.0, 0.5]), np.array([0.3, 0.1, 0.0]), Sphere([0.5, 0.0, 0.5], 0.05)
    np.testing.assert_array_equal(loaded.raw(y, yd, [ob], [0.7, 0, 0.5], 1.5), model.raw(y, yd, [ob], [0.7, 0, 0.5], 1.5))
    with pytest.raises(ModelFileError, match="a neural model file, and a linear model was asked for"):
        load_model_file(path, family="linear")
    linear = CouplingModel.hand_tuned().save(tmp_path / "linear.npz", dmp=dmp)
    with pytest.raises(ModelFileError, match="a linear model file, and a neural model was asked for"):
        load_model_file(linear, family="neural")
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files if k != "network.layer1.biases"}
    np.savez(tmp_path / "broken.npz", **arrays)
    with pytest.raises(ModelFileError, match="broken.npz: .*layer1.biases"):
        load_model_file(tmp_path / "broken.npz")


def test_a_running_controller_falls_back_to_hand_tuned_when_the_model_is_refused(tmp_path):
    assert isinstance(load_model_file(default_model_path())[1], NeuralCouplingModel)  # the shipped default
    wrong = CouplingParameters(model_file=str(default_model_path()), model_family="linear")
    with pytest.raises(ModelFileError):
        build_coupling(wrong)
    choice = build_coupling(wrong, fall_back=True)
    assert choice.dmp is None and choice.coupling.metadata["method"] == "hand_tuned"
    assert "model refused" in choice.description and any("linear model was asked for" in w for w in choice.warnings)
    with pytest.raises(ModelFileError, match="no such model file"):  # a wrong path is a configuration error
        build_coupling(CouplingParameters(model_file=str(tmp_path / "missing.npz")), fall_back=True)


@pytest.fixture(scope="module")
def small_set(tmp_path_factory):
    from dmp_obstacle_avoidance.learning.workspace_demos import generate_workspace_demo_set
    folder = generate_workspace_demo_set(tmp_path_factory.mktemp("demos") / "w", seed=3, n_subjects=1,
                                         scenes_per_subject=16, shapes=("sphere", "box"))
    return load_demo_set(folder)


def test_learning_a_neural_term_reduces_its_error_and_runs_in_the_compiled_tick(small_set, tmp_path):
    """Learnt on 16 trials, the network fits the curvature targets clearly better than zero does; the
    model runs through the controller's compiled tick (the numpy tick agreeing) with finite
    setpoints; a set whose obstacle trials all pass through their obstacles is refused."""
    from dmp_obstacle_avoidance.control.config import ControllerConfig
    from dmp_obstacle_avoidance.control.rollout import rollout_scene
    from dmp_obstacle_avoidance.learning.held_out import trial_scene
    from dmp_obstacle_avoidance.learning.neural_fit import Samples, learn_neural_coupling
    from dmp_obstacle_avoidance.learning.coupling_fit import coupling_targets
    messages = []
    dmp, model, report = learn_neural_coupling(small_set, NeuralConfig(hidden=[32, 32]), corrective_iterations=1,
                                               progress=messages.append, epochs=40, later_epochs=20)
    assert any("corrective iteration 1/1" in m for m in messages)
    samples = Samples()
    for trial in small_set.with_obstacles():
        tt = coupling_targets(dmp, trial)
        samples.add(model.config, tt.y, tt.yd, tt.target, tt)
    X, K, W = samples.arrays()
    zero = float(np.average((K * K).sum(axis=1), weights=W))
    residual = model.network(X) - K
    # measured: 0.68 of zero's error on these 16 trials (the demonstrator's detours are planned from
    # the whole obstacle, so part of the target is not a function of the current state)
    assert float(np.average((residual * residual).sum(axis=1), weights=W)) < 0.8 * zero
    trial = small_set.with_obstacles()[0]
    scene = trial_scene(trial)
    compiled = rollout_scene(scene, model, dmp, ControllerConfig(barrier=False))
    reference = rollout_scene(scene, model, dmp, ControllerConfig(barrier=False, backend="numpy"))
    assert np.all(np.isfinite(compiled.y))
    np.testing.assert_allclose(compiled.y, reference.y, atol=1e-6)
    uncoupled = rollout_scene(scene, None, dmp, ControllerConfig(barrier=False)).y
    n = min(len(uncoupled), len(compiled.y))
    assert np.abs(compiled.y[:n] - uncoupled[:n]).max() > 1e-3  # the term acts
    # every obstacle trial through its obstacle: refused with the reason
    through = [type(tr)(tr.t, tr.y, tr.kind, [Sphere(tr.y[len(tr.y) // 2], 0.05)], file=tr.file)
               if tr.kind == "obstacle" else tr for tr in small_set.trials]
    with pytest.raises(DemonstrationError, match="every obstacle trial .* passes through its obstacle"):
        learn_neural_coupling(DemoSet(through, small_set.root), corrective_iterations=0)


@pytest.mark.parametrize("family", ["neural", "linear"])
def test_the_compiled_term_the_unrolls_use_is_the_models(family):
    """``CompiledCouplingTerm`` (the corrective iterations' and evaluate's callable) gives the
    model's own filtered term, obstacles swapped between calls included."""
    from dmp_obstacle_avoidance.compiled.coupling_term import CompiledCouplingTerm
    from dmp_obstacle_avoidance.coupling import CouplingSafety
    model = random_model(curvature_max=5.0) if family == "neural" else CouplingModel.hand_tuned(gamma=(900.0, 700.0, 30.0))
    model.safety = CouplingSafety(max_norm=50.0, project_orthogonal=True)
    term = CompiledCouplingTerm(model)
    rng = np.random.default_rng(2)
    scenes = [[Sphere([0.5, 0.0, 0.5], 0.05)], [Box([0.5, 0.05, 0.45], [0.1, 0.06, 0.08]),
                                                Cylinder([0.4, -0.1, 0.5], 0.03, 0.2, velocity=[0.0, 0.1, 0.0])]]
    for i in range(60):
        obstacles = scenes[i % 2]
        y, yd = rng.uniform([0.3, -0.2, 0.35], [0.7, 0.2, 0.6]), rng.normal(size=3) * 0.4
        goal, tau = rng.uniform([0.3, -0.2, 0.35], [0.7, 0.2, 0.6]), rng.uniform(0.5, 3.0)
        expected = model(0.0, y, yd, obstacles, goal=goal, tau=tau)
        np.testing.assert_allclose(term(0.0, y, yd, obstacles, goal=goal, tau=tau), expected, atol=1e-9 * max(1.0, np.abs(expected).max()))
