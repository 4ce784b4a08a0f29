"""Model files: save and load a DMP with its coupling model (format:
``model_format``), where the default model lives, and routing by shape.

``load_model_file`` returns ``(dmp, model)``; what a controller runs with
(explicit file, default model, hand-tuned fallback) is chosen by
``control.coupling_factory.build_coupling``.
"""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple, Optional, Tuple

from dmp_obstacle_avoidance.common.paths import config_path
from dmp_obstacle_avoidance.coupling import model_format
from dmp_obstacle_avoidance.coupling.model_format import ModelFileError
from dmp_obstacle_avoidance.coupling.models import CouplingModel, ShapeRoutedCoupling
from dmp_obstacle_avoidance.coupling.neural import NeuralCouplingModel
from dmp_obstacle_avoidance.coupling.safety import CouplingSafety
from dmp_obstacle_avoidance.dmp import DMP


def save_model(path, dmp: DMP, model: CouplingModel, metadata: Optional[dict] = None) -> Path:
    return model.save(path, dmp=dmp, metadata=metadata)


FAMILY_CLASSES = {"linear": CouplingModel, "neural": NeuralCouplingModel}


def load_model_file(path, safety: Optional[CouplingSafety] = None, family: str = "auto") -> Tuple[DMP, object]:
    """``(dmp, coupling model)`` of either family; ``safety`` overrides the filter stored with
    the model. ``family`` ``linear`` or ``neural`` refuses a file of the other one
    (``ModelFileError``); ``auto`` takes what the file holds."""
    contents = model_format.read(path)
    if family not in ("auto",) + tuple(FAMILY_CLASSES):
        raise ValueError(f"family must be auto, linear or neural, got {family!r}")
    if family != "auto" and contents.family != family:
        raise ModelFileError(f"{contents.path}: a {contents.family} model file, and a {family} model was asked for")
    model = FAMILY_CLASSES[contents.family].from_file_contents(contents, safety)
    model.dmp = contents.dmp
    return model.dmp, model


def default_model_path() -> Path:
    return config_path("models", "default_model.npz")


def route_by_shape(model: CouplingModel, fallback: CouplingModel, safety: Optional[CouplingSafety] = None):
    """``model`` for the obstacle shapes it was trained on (metadata
    ``trained_shapes``), ``fallback`` for the others; ``model`` itself when the
    file does not say what it was trained on."""
    shapes = model.metadata.get("trained_shapes")
    if not shapes:
        return model
    return ShapeRoutedCoupling({kind: model for kind in shapes}, fallback, safety or model.safety)


class LoadedModel(NamedTuple):
    dmp: Optional[DMP]
    coupling: object          # CouplingModel, ShapeRoutedCoupling, or None (no model asked for)
    description: str


def load_model(model_file: str, use_default: bool, safety: Optional[CouplingSafety],
               fallback: Optional[CouplingModel] = None, family: str = "auto") -> LoadedModel:
    """The learnt model a controller is configured with: an explicit
    ``model_file`` (must load), else the default model when ``use_default``,
    else none (``LoadedModel(None, None, "hand-tuned")``: the caller builds the
    hand-tuned term). With ``fallback``, obstacles of shapes the model was not
    trained on get ``fallback`` (``route_by_shape``). The whole selection
    policy, hand-tuned term included, is ``control.coupling_factory``."""
    if model_file:
        path, what = Path(model_file), "learnt model"
    elif use_default:
        path, what = default_model_path(), "default learnt model"
    else:
        return LoadedModel(None, None, "hand-tuned")
    dmp, model = load_model_file(path, safety, family)
    description = f"{model.family} {what} {path}"
    if fallback is not None:
        routed = route_by_shape(model, fallback, safety)
        if routed is not model:
            description += f" for {', '.join(model.metadata['trained_shapes'])}; other shapes hand-tuned"
        model = routed
    return LoadedModel(dmp, model, description)
