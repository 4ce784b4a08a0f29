"""The model file format: a DMP and a coupling model's arrays in one ``.npz``.

Two families: ``linear`` (``weights``, ``feature_scale`` and the feature
basis's config in ``basis``; files without a ``family`` entry are linear) and
``neural`` (the network's arrays as ``network.<name>`` and the
``NeuralConfig`` in ``basis``).

Plain arrays and numbers only, read with ``allow_pickle=False``; nested
configs are stored as JSON text. Every problem (missing file, not an npz,
truncated, missing keys, wrong format or version) raises ``ModelFileError``
with the reason. This module knows the layout, not the model classes
(``models.CouplingModel.save/load`` and ``model_files`` build on it).
"""
from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from dmp_obstacle_avoidance.dmp import DMP

FORMAT = "dmp_obstacle_avoidance.model"
VERSION = 1
FAMILIES = ("linear", "neural")


class ModelFileError(ValueError):
    pass


@dataclass
class ModelContents:
    """What a model file holds, decoded but not yet built into a model."""

    path: Path
    dmp: DMP
    family: str
    weights: Optional[np.ndarray]        # linear
    feature_scale: Optional[np.ndarray]  # linear
    basis: dict                          # the feature basis's or the network's config
    safety: Optional[dict]
    metadata: dict
    arrays: dict                         # neural: the network's arrays, by name


def _write(path, dmp: DMP, family: str, arrays: dict, safety: dict, basis: dict, metadata: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    dmp_data = {f"dmp.{k}": np.asarray(v) for k, v in dmp.to_dict().items()}
    np.savez(path, format=np.asarray(FORMAT), version=np.asarray(VERSION), family=np.asarray(family),
             safety=np.asarray(json.dumps(safety)), basis=np.asarray(json.dumps(basis)),
             metadata=np.asarray(json.dumps(metadata, default=float)), **arrays, **dmp_data)
    return path


def write(path, dmp: DMP, weights, feature_scale, safety: dict, basis: dict, metadata: dict) -> Path:
    """A linear model's file."""
    return _write(path, dmp, "linear", {"weights": np.asarray(weights, float),
                                        "feature_scale": np.asarray(feature_scale, float)}, safety, basis, metadata)


def write_neural(path, dmp: DMP, network: dict, config: dict, safety: dict, metadata: dict) -> Path:
    """A neural model's file: ``network`` its arrays by name, ``config`` its ``NeuralConfig``."""
    arrays = {f"network.{name}": np.asarray(value, float) for name, value in network.items()}
    return _write(path, dmp, "neural", arrays, safety, config, metadata)


def read(path) -> ModelContents:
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
        family = str(arrays["family"]) if "family" in arrays else "linear"
        if family not in FAMILIES:
            raise ModelFileError(f"{path}: unknown model family {family!r} (this code reads {', '.join(FAMILIES)})")
        network = {k[len("network."):]: v for k, v in arrays.items() if k.startswith("network.")}
        if family == "neural" and not network:
            raise ModelFileError(f"{path}: a neural model file without network arrays")
        return ModelContents(
            path=path,
            dmp=DMP.from_dict({k[4:]: v for k, v in arrays.items() if k.startswith("dmp.")}),
            family=family,
            weights=arrays["weights"] if family == "linear" else None,
            feature_scale=arrays["feature_scale"] if family == "linear" else None,
            basis=json.loads(str(arrays["basis"])),
            safety=json.loads(str(arrays["safety"])) if "safety" in arrays else None,
            metadata=json.loads(str(arrays["metadata"])), arrays=network)
    except KeyError as exc:
        raise ModelFileError(f"{path}: model file is missing {exc}") from None
    except ModelFileError:
        raise
    except (ValueError, TypeError, json.JSONDecodeError) as exc:
        raise ModelFileError(f"{path}: {exc}") from None
