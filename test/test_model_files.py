"""Model files: round trip and every way a file can be wrong."""
import numpy as np
import pytest

from dmp_obstacle_avoidance.coupling import CouplingModel, CouplingSafety
from dmp_obstacle_avoidance.dmp import DMP
from dmp_obstacle_avoidance.coupling.features import FeatureBasis
from dmp_obstacle_avoidance.coupling.model_files import ModelFileError, load_model_file, save_model
from dmp_obstacle_avoidance.geometry.shapes import Sphere


@pytest.fixture
def saved(tmp_path):
    basis = FeatureBasis.from_config({"k": [1, 2], "n_surface_points": 2})
    rng = np.random.default_rng(0)
    model = CouplingModel(basis, rng.normal(size=(3, basis.n_regressors)), rng.uniform(0.5, 2, basis.n_regressors),
                          metadata={"method": "ridge", "training_mse": [1.0, 2.0, 3.0]})
    dmp = DMP.minimum_jerk(1.5)
    return save_model(tmp_path / "m.npz", dmp, model), dmp, model


def test_round_trip(saved):
    path, dmp, model = saved
    dmp2, model2 = load_model_file(path, CouplingSafety(max_norm=5.0))
    assert np.array_equal(model2.weights, model.weights) and model2.basis.n_features == model.basis.n_features
    ob = [Sphere([0.3, 0, 0], 0.1)]
    y, yd = np.array([0.0, 0.02, 0.0]), np.array([1.0, 0.0, 0.0])
    assert np.allclose(model2.raw(y, yd, ob), model.raw(y, yd, ob))
    assert model2.metadata["method"] == "ridge" and model2.safety.max_norm == 5.0
    assert np.allclose(dmp2.rollout().y, dmp.rollout().y)


def test_bad_files_raise_clear_errors(saved, tmp_path):
    path, _, _ = saved
    with pytest.raises(ModelFileError, match="no such model file"):
        load_model_file(tmp_path / "missing.npz")
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    with pytest.raises(ModelFileError, match="not a readable"):
        load_model_file(truncated)
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"PK\x03\x04" + b"\x00" * 200)
    with pytest.raises(ModelFileError, match="not a readable"):
        load_model_file(corrupt)
    data = dict(np.load(path, allow_pickle=False))
    for change, message in [({"weights": np.zeros((3, 5))}, "weights must have shape"),
                            ({"format": np.asarray("something else")}, "not a dmp_obstacle_avoidance.model"),
                            ({"version": np.asarray(99)}, "version 99"),
                            ({"dmp.weights": np.zeros((2, 2))}, "weights have shape")]:
        bad = tmp_path / "bad.npz"
        np.savez(bad, **{**data, **change})
        with pytest.raises(ModelFileError, match=message):
            load_model_file(bad)
    missing = {k: v for k, v in data.items() if k != "basis"}
    np.savez(tmp_path / "nobasis.npz", **missing)
    with pytest.raises(ModelFileError, match="missing 'basis'"):
        load_model_file(tmp_path / "nobasis.npz")
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, **{**data, "metadata": np.array([{"a": 1}], dtype=object)})
    with pytest.raises(ModelFileError):
        load_model_file(pickled)  # allow_pickle=False refuses object arrays


def test_safety_filter_is_stored_with_the_model(tmp_path):
    basis = FeatureBasis.from_config({"k": [1], "beta": [1.0], "n_surface_points": 0})
    model = CouplingModel(basis, np.ones((3, basis.n_regressors)),
                          safety=CouplingSafety(max_norm=7.0, project_orthogonal=True))
    path = save_model(tmp_path / "s.npz", DMP.minimum_jerk(1.0), model)
    _, loaded = load_model_file(path)
    assert loaded.safety.max_norm == 7.0 and loaded.safety.project_orthogonal
    _, overridden = load_model_file(path, CouplingSafety())
    assert not overridden.safety.project_orthogonal


def test_coupling_model_save_and_load_methods(saved, tmp_path):
    _, dmp, model = saved
    with pytest.raises(ValueError, match="holds the DMP"):
        model.save(tmp_path / "no_dmp.npz")
    model.dmp = dmp
    path = model.save(tmp_path / "again.npz", metadata={"note": "x"})
    loaded = CouplingModel.load(path)
    assert np.array_equal(loaded.weights, model.weights)
    assert np.array_equal(loaded.feature_scale, model.feature_scale)
    assert loaded.metadata["note"] == "x" and loaded.metadata["method"] == "ridge"
    assert np.allclose(loaded.dmp.rollout().y, dmp.rollout().y)
    (tmp_path / "broken.npz").write_bytes(path.read_bytes()[:200])
    with pytest.raises(ModelFileError):
        CouplingModel.load(tmp_path / "broken.npz")
