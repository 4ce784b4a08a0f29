"""The shipped default model: what it was learnt from, that it meets the
learning acceptance on its held-out trials through the controller, and how
obstacles of shapes a model never saw are routed to the hand-tuned term. That
``make model`` rebuilds it is a bench row (``bench/bench_learning.py``,
``default_model_rebuild``: 4 min of the suite on a slow, busy machine)."""
import copy

import numpy as np
import pytest

from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.coupling_factory import CouplingParameters, build_coupling
from dmp_obstacle_avoidance.coupling import CouplingModel, CouplingSafety, ShapeRoutedCoupling
from dmp_obstacle_avoidance.coupling.neural import NeuralCouplingModel
from dmp_obstacle_avoidance.learning.default_model import DEMO_OPTIONS, HELD_OUT_EVERY, LEARN_OPTIONS
from dmp_obstacle_avoidance.learning.held_out import summarise, unroll_trials
from dmp_obstacle_avoidance.learning.workspace_demos import generate_workspace_trials
from dmp_obstacle_avoidance.learning.demonstrations import DemoSet
from dmp_obstacle_avoidance.coupling.model_files import default_model_path, load_model, load_model_file, route_by_shape
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Sphere


@pytest.fixture(scope="module")
def shipped():
    return load_model_file(default_model_path())


@pytest.fixture(scope="module")
def sphere_and_box_model(shipped):
    """The shipped model as if it had seen spheres and boxes only."""
    model = copy.copy(shipped[1])
    model.metadata = {**model.metadata, "trained_shapes": ["box", "sphere"]}
    return model


def test_shipped_model_says_what_it_was_learnt_from(shipped):
    _, model = shipped
    assert isinstance(model, NeuralCouplingModel) and LEARN_OPTIONS["model"] == "neural"
    assert model.metadata["trained_shapes"] == sorted(DEMO_OPTIONS["shapes"]) == ["box", "cylinder", "ellipsoid", "sphere"]
    assert model.metadata["method"] == "mlp" and model.network.hidden == LEARN_OPTIONS["hidden"] == [64, 64]
    assert model.metadata["corrective_iterations"] == LEARN_OPTIONS["corrective_iterations"] == 3
    assert model.metadata["n_trials"] == 192
    # learnt on the obstacles as the shipped controller shows them to its coupling term
    assert model.metadata["obstacle_inflation"] == LEARN_OPTIONS["obstacle_inflation"] == \
        ControllerConfig().obstacle_inflation


def test_shipped_model_on_its_held_out_trials_through_the_controller(shipped):
    trials = generate_workspace_trials(DEMO_OPTIONS["seed"], DEMO_OPTIONS["n_subjects"],
                                       DEMO_OPTIONS["scenes_per_subject"], DEMO_OPTIONS["shapes"])
    _, held = DemoSet(trials).split(HELD_OUT_EVERY)
    assert len(held.trials) == 48 and {t.obstacles[0].kind for t in held.trials} == set(DEMO_OPTIONS["shapes"])
    choice = build_coupling()
    hand = CouplingParameters().hand_tuned()
    learnt_runs = unroll_trials(held.trials, choice.coupling, choice.dmp, ControllerConfig())
    learnt_on = summarise(learnt_runs)
    # the model `learn` ships does not collide on its own held-out trials (the barrier on) ...
    assert learnt_on["collisions"] == 0 and learnt_on["min_clearance"] > 0.0
    assert learnt_on["goal_misses"] <= 6   # goals the tool points cannot reach beside the obstacle
    # ... and follows the demonstrations more closely than the hand-tuned term does: the point of learning
    # (docs/learning.md has the figures on all 48; compared here on every third, 16 of each shape's)
    every_third = held.trials[::3]
    assert {t.obstacles[0].kind for t in every_third} == set(DEMO_OPTIONS["shapes"])
    learnt_on = summarise(learnt_runs[::3])
    hand_on = summarise(unroll_trials(every_third, hand, choice.dmp, ControllerConfig()))
    assert np.all(np.array(learnt_on["nmse_median"]) < np.array(hand_on["nmse_median"])), (learnt_on, hand_on)
    # with the barrier off, on the first two of each shape among those
    two_of_each = [t for kind in DEMO_OPTIONS["shapes"] for t in
                   [t for t in every_third if t.obstacles[0].kind == kind][:2]]
    assert len(two_of_each) == 2 * len(DEMO_OPTIONS["shapes"])
    off = ControllerConfig(barrier=False)
    learnt_off = summarise(unroll_trials(two_of_each, choice.coupling, choice.dmp, off))
    hand_off = summarise(unroll_trials(two_of_each, hand, choice.dmp, off))
    assert np.all(np.array(learnt_off["nmse_median"]) < np.array(hand_off["nmse_median"])), (learnt_off, hand_off)


def test_untrained_shapes_go_to_the_fallback(sphere_and_box_model):
    model = sphere_and_box_model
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
