"""Model files: a DMP and a learnt coupling model in one ``.npz``.

Plain arrays and numbers only, loaded with ``allow_pickle=False``; nested
configs are stored as JSON text. Every problem (missing file, not an npz,
truncated, missing keys, shapes that do not match the basis) raises
``ModelFileError`` with the reason.
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Optional, Tuple

import numpy as np

from .coupling import CouplingModel, CouplingSafety
from .dmp import DMP
from .features import FeatureBasis

FORMAT = "dmp_obstacle_avoidance.model"
VERSION = 1


class ModelFileError(ValueError):
    pass


def save_model(path, dmp: DMP, model: CouplingModel, metadata: Optional[dict] = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    dmp_data = {f"dmp.{k}": np.asarray(v) for k, v in dmp.to_dict().items()}
    meta = {**model.metadata, **(metadata or {})}
    from dataclasses import asdict
    np.savez(path, format=np.asarray(FORMAT), version=np.asarray(VERSION),
             weights=model.weights, feature_scale=model.feature_scale,
             safety=np.asarray(json.dumps(asdict(model.safety))),
             basis=np.asarray(json.dumps(model.basis.to_dict())),
             metadata=np.asarray(json.dumps(meta, default=float)), **dmp_data)
    return path


def load_model_file(path, safety: Optional[CouplingSafety] = None) -> Tuple[DMP, CouplingModel]:
    """``(dmp, coupling model)``; ``safety`` overrides the filter stored with the model."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: no such model file")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise ModelFileError(f"{path}: not a readable .npz model file ({exc})") from None
    try:
        if str(arrays["format"]) != FORMAT:
            raise ModelFileError(f"{path}: not a {FORMAT} file (format {arrays['format']!s})")
        if int(arrays["version"]) != VERSION:
            raise ModelFileError(f"{path}: model file version {int(arrays['version'])}, this code reads {VERSION}")
        basis = FeatureBasis.from_config(json.loads(str(arrays["basis"])))
        metadata = json.loads(str(arrays["metadata"]))
        dmp = DMP.from_dict({k[4:]: v for k, v in arrays.items() if k.startswith("dmp.")})
        if safety is None and "safety" in arrays:
            safety = CouplingSafety(**json.loads(str(arrays["safety"])))
        model = CouplingModel(basis, arrays["weights"], arrays["feature_scale"], safety=safety, metadata=metadata)
    except KeyError as exc:
        raise ModelFileError(f"{path}: model file is missing {exc}") from None
    except (ValueError, TypeError, json.JSONDecodeError) as exc:
        if isinstance(exc, ModelFileError):
            raise
        raise ModelFileError(f"{path}: {exc}") from None
    return dmp, model


def default_model_path() -> Path:
    from .paths import config_path
    return config_path("models", "default_model.npz")


def route_by_shape(model: CouplingModel, fallback: CouplingModel, safety: Optional[CouplingSafety] = None):
    """``model`` for the obstacle shapes it was trained on (metadata
    ``trained_shapes``), ``fallback`` for the others; ``model`` itself when the
    file does not say what it was trained on."""
    shapes = model.metadata.get("trained_shapes")
    if not shapes:
        return model
    from .coupling import ShapeRoutedCoupling
    return ShapeRoutedCoupling({kind: model for kind in shapes}, fallback, safety or model.safety)


def load_model(model_file: str, use_default: bool, safety: CouplingSafety, fallback: Optional[CouplingModel] = None):
    """What a node runs with: ``(dmp or None, coupling or None, description)``.

    An explicit ``model_file`` must load; the default learnt model is used when
    asked for; otherwise the caller falls back to the hand-tuned coupling.
    With ``fallback``, obstacles of shapes the model was not trained on get
    ``fallback`` instead (``route_by_shape``)."""
    if model_file:
        path, what = Path(model_file), "learnt model"
    elif use_default:
        path, what = default_model_path(), "default learnt model"
    else:
        return None, None, "hand-tuned"
    dmp, model = load_model_file(path, safety)
    description = f"{what} {path}"
    if fallback is not None:
        routed = route_by_shape(model, fallback, safety)
        if routed is not model:
            description += f" for {', '.join(model.metadata['trained_shapes'])}; other shapes hand-tuned"
        model = routed
    return dmp, model, description
