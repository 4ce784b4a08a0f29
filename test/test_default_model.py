"""The shipped default model: what it was learnt from, that it meets the
learning acceptance on its held-out trials, that one command rebuilds it, and
how obstacles of shapes it never saw are routed to the hand-tuned term."""
import numpy as np
import pytest

from dmp_obstacle_avoidance.coupling import CouplingModel, CouplingSafety, ShapeRoutedCoupling
from dmp_obstacle_avoidance.learning.coupling_fit import evaluate_trial
from dmp_obstacle_avoidance.learning.default_model import DEMO_OPTIONS, HELD_OUT_EVERY, build_default_model
from dmp_obstacle_avoidance.learning.generator import generate_trials
from dmp_obstacle_avoidance.learning.demonstrations import DemoSet
from dmp_obstacle_avoidance.coupling.model_files import default_model_path, load_model, load_model_file, route_by_shape
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Sphere


@pytest.fixture(scope="module")
def shipped():
    return load_model_file(default_model_path())


def test_shipped_model_says_what_it_was_learnt_from(shipped):
    _, model = shipped
    assert model.metadata["trained_shapes"] == sorted(DEMO_OPTIONS["shapes"])
    assert model.metadata["method"] == "ridge" and model.metadata["corrective_iterations"] == 2
    assert model.basis.n_regressors == 615


def test_shipped_model_on_its_held_out_trials(shipped):
    dmp, model = shipped
    options = {k: v for k, v in DEMO_OPTIONS.items() if k != "seed"}
    trials = generate_trials(DEMO_OPTIONS["seed"], **options)
    _, held = DemoSet(trials).split(HELD_OUT_EVERY)
    assert len(held.trials) == 57
    worst = np.zeros(3)
    for trial in held.trials:
        result = evaluate_trial(dmp, model, trial, dt=0.004)
        assert not result.diverged, trial.file
        assert result.min_clearance > 0, trial.file
        assert result.goal_error < 0.01, trial.file
        worst = np.maximum(worst, result.nmse)
    # README: unrolled NMSE per axis at most 0.115 / 0.044 / 0.454 (measured with dt 0.002; 0.004 gives the same)
    assert np.all(worst <= [0.12, 0.05, 0.46]), worst


def test_one_command_rebuilds_the_shipped_model(shipped, tmp_path):
    _, model = shipped
    path = build_default_model(tmp_path / "model.npz", tmp_path / "demos")
    _, rebuilt = load_model_file(path)
    assert np.allclose(rebuilt.weights, model.weights, rtol=1e-6, atol=1e-9 * np.abs(model.weights).max())
    assert np.allclose(rebuilt.feature_scale, model.feature_scale, rtol=1e-9)


def test_untrained_shapes_go_to_the_fallback(shipped):
    _, model = shipped
    hand = CouplingModel.hand_tuned()
    routed = route_by_shape(model, hand)
    assert isinstance(routed, ShapeRoutedCoupling)
    y, yd, goal = np.array([0.5, -0.1, 0.45]), np.array([0.0, 0.4, 0.0]), np.array([0.5, 0.3, 0.45])
    sphere = Sphere([0.5, 0.0, 0.43], 0.05)
    box = Box([0.52, 0.02, 0.40], [0.08, 0.08, 0.08])
    cylinder = Cylinder([0.48, 0.03, 0.45], 0.04, 0.3)
    both = routed.raw(y, yd, [sphere, box, cylinder], goal=goal)
    expected = model.raw(y, yd, [sphere, box], goal=goal) + hand.raw(y, yd, [cylinder], goal=goal)
    assert np.allclose(both, expected)
    assert np.linalg.norm(hand.raw(y, yd, [cylinder], goal=goal)) > 1.0  # the fallback does contribute
    Y, YD = np.stack([y, y + 0.01]), np.stack([yd, yd])
    assert np.allclose(routed.raw_batch(Y, YD, [sphere, cylinder], goal=goal)[0],
                       routed.raw(y, yd, [sphere, cylinder], goal=goal))


def test_a_model_without_shape_metadata_serves_every_shape():
    model = CouplingModel.hand_tuned()
    assert route_by_shape(model, CouplingModel.hand_tuned(gamma=(1.0, 1.0, 1.0))) is model


def test_load_model_routes_and_says_so(tmp_path):
    safety = CouplingSafety(max_norm=50.0, project_orthogonal=True)
    dmp, coupling, text = load_model("", True, safety, fallback=CouplingModel.hand_tuned())
    assert isinstance(coupling, ShapeRoutedCoupling) and coupling.safety == safety
    assert "other shapes hand-tuned" in text and dmp is not None
    assert load_model("", False, safety) == (None, None, "hand-tuned")
