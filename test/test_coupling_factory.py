"""The controller's coupling selection (control.coupling_factory) and the
controller's enums and obstacle verbs that replaced node-side logic."""
import numpy as np
import pytest

from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.control.coupling_factory import CouplingParameters, build_coupling
from dmp_obstacle_avoidance.control.modes import Mode, Reason
from dmp_obstacle_avoidance.coupling import CouplingModel, ShapeRoutedCoupling
from dmp_obstacle_avoidance.coupling.model_files import ModelFileError, default_model_path
from dmp_obstacle_avoidance.coupling.neural import NeuralCouplingModel
from dmp_obstacle_avoidance.geometry.shapes import Cylinder, Sphere
from dmp_obstacle_avoidance.common.parameters import defaults as parameter_defaults
from dmp_obstacle_avoidance.ros.parameter_tables import CONTROLLER


def test_parameters_match_the_node_table():
    defaults = parameter_defaults(CONTROLLER)
    params = CouplingParameters()
    for name in CouplingParameters.__dataclass_fields__:
        value = getattr(params, name)
        expected = defaults[name]
        assert (list(value) == list(expected)) if isinstance(value, (list, tuple)) else value == pytest.approx(expected), name


def test_default_is_the_shipped_model_for_every_shape():
    assert default_model_path().is_file()
    choice = build_coupling()
    assert isinstance(choice.coupling, ShapeRoutedCoupling) and not choice.warnings
    assert choice.dmp is not None and "default learnt model" in choice.description
    # the default set has all four shapes: none goes to the hand-tuned fallback
    assert set(choice.coupling.models) == {"sphere", "ellipsoid", "cylinder", "box"}
    assert choice.coupling.fallback.metadata["method"] == "hand_tuned"
    assert choice.coupling.safety.max_norm == CouplingParameters().coupling_max and choice.coupling.safety.project_orthogonal
    assert build_coupling(CouplingParameters(coupling_max=100.0)).coupling.safety.max_norm == 100.0  # the parameter's clamp
    y, yd, goal = np.array([0.5, -0.2, 0.45]), np.array([0.0, 0.4, 0.0]), np.array([0.5, 0.3, 0.45])
    cylinder, sphere = Cylinder([0.5, -0.1, 0.4], 0.04, 0.2), Sphere([0.5, -0.1, 0.46], 0.05)
    hand = CouplingParameters().hand_tuned()
    for obstacle in (cylinder, sphere):
        learnt = choice.coupling.models[obstacle.kind]
        assert np.allclose(choice.coupling.raw(y, yd, [obstacle], goal, 2.0), learnt.raw(y, yd, [obstacle], goal, 2.0))
        assert not np.allclose(learnt.raw(y, yd, [obstacle], goal, 2.0), hand.raw(y, yd, [obstacle], goal, 2.0))


def test_hand_tuned_only_and_an_untrained_shape_policy():
    choice = build_coupling(CouplingParameters(use_learnt_model=False, gamma=[100.0, 200.0, 3.0]))
    assert choice.dmp is None and isinstance(choice.coupling, CouplingModel)
    assert choice.coupling.metadata["gamma"] == [100.0, 200.0, 3.0] and choice.description.startswith("hand-tuned")
    learnt_everywhere = build_coupling(CouplingParameters(untrained_shapes="model"))
    assert isinstance(learnt_everywhere.coupling, NeuralCouplingModel)  # no routing: the model for every shape


def test_an_explicit_file_must_load(tmp_path):
    with pytest.raises(ModelFileError, match="no such model file"):
        build_coupling(CouplingParameters(model_file=str(tmp_path / "missing.npz")))


def test_a_missing_default_falls_back_with_a_warning(monkeypatch, tmp_path):
    import dmp_obstacle_avoidance.control.coupling_factory as factory
    monkeypatch.setattr(factory, "default_model_path", lambda: tmp_path / "none.npz")
    choice = factory.build_coupling()
    assert choice.warnings and "no default model" in choice.warnings[0]
    assert choice.coupling.metadata["method"] == "hand_tuned"


def test_modes_and_reasons_are_members_that_read_as_their_text():
    c = ReactiveController(config=ControllerConfig())
    assert c.mode is Mode.WAITING and c.reason is Reason.NO_STATE and c.mode == "waiting"
    c.update_measurement([0.5, -0.3, 0.5], None, 0.0)
    c.tick(0.001, 0.001)
    assert c.mode is Mode.HOLDING and c.reason is Reason.HOLDING
    assert c.tick(0.2, 0.001).mode is Mode.HOLDING and c.reason is Reason.STALE and c.reason.is_warning
    assert f"{c.mode}: {c.reason}" == "holding: end-effector state is stale"


def test_obstacle_verbs_and_the_planned_path():
    c = ReactiveController(config=ControllerConfig())
    c.update_measurement([0.5, -0.3, 0.5], None, 0.0)
    c.tick(0.001, 0.001)
    assert c.planned_path().shape == (0, 3)  # not moving: nothing planned
    c.set_goal([0.5, 0.3, 0.5])
    path = c.planned_path(points=20)
    assert path.shape == (21, 3) and np.allclose(path[0], c.state.y)
    assert np.linalg.norm(path[-1] - [0.5, 0.3, 0.5]) < 0.01 and c.state.t == 0.0  # the state itself is untouched
    version = c.obstacles_version
    c.upsert_obstacle(("a", 1), Sphere([0.5, 0.0, 0.5], 0.05), 0.0)
    # the controlled point's obstacle (the coupling's), its exact growth, then its copies for the tool
    # points (the barrier's; none by default: the arm's links have their own rows)
    points = len(c.config.tool_point_offsets)
    assert c.obstacles_version != version and len(c.obstacles()) == 2 + points and c.obstacle_layout().coupling_rows == 1
    assert c.obstacle_layout().barrier_first == 1
    assert not c.refresh_obstacle(("a", 1), ("another",), 0.01)  # a different signature: not a mere refresh
    assert c.delete_obstacle(("a", 1)) and c.obstacles() == []
    c.upsert_obstacle(("a", 2), Sphere([0.5, 0.0, 0.5], 0.05), 0.0)
    c.clear_obstacles("a")
    assert c.obstacles() == []
    c.config = ControllerConfig(obstacle_timeout=0.5)  # a live change reaches the registry
    assert c.registry.timeout == 0.5
