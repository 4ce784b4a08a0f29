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


def load_model(model_file: str, use_default: bool, safety: CouplingSafety):
    """What a node runs with: ``(dmp or None, coupling or None, description)``.

    An explicit ``model_file`` must load; the default learnt model is used when
    asked for; otherwise the caller falls back to the hand-tuned coupling."""
    if model_file:
        dmp, model = load_model_file(model_file, safety)
        return dmp, model, f"learnt model {model_file}"
    if use_default:
        path = default_model_path()
        dmp, model = load_model_file(path, safety)
        return dmp, model, f"default learnt model {path}"
    return None, None, "hand-tuned"
