"""Small vector helpers shared by every layer: validated 3-vectors and unit
directions with a fallback."""
from __future__ import annotations

import numpy as np


def finite_vector(value, what: str = "value", size: int = 3) -> np.ndarray:
    """``value`` as a float array of shape ``(size,)``; ``ValueError`` naming
    ``what`` unless it is ``size`` finite numbers."""
    try:
        arr = np.asarray(value, float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be {size} finite numbers, got {value!r}") from None
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be {size} finite numbers, got {value!r}")
    return arr


def finite_vector3(value, what: str = "value") -> np.ndarray:
    return finite_vector(value, what, 3)


def is_finite_vector3(value) -> bool:
    """True for an array of shape (3,) with finite entries (no exception, no copy)."""
    return value.shape == (3,) and bool(np.all(np.isfinite(value)))


_WORLD_AXES = np.eye(3)


def orthogonal_unit(u: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Unit vectors orthogonal to ``u`` (..., 3), towards ``axis`` where
    possible; where ``u`` is parallel to ``axis`` too, towards the world axis
    least aligned with ``u``. The head-on fallback of the coupling features
    (``compiled.coupling.unit_fallback`` is the same for one vector)."""
    un = np.sqrt(np.einsum("...i,...i->...", u, u))[..., None]
    uh = u / np.maximum(un, 1e-300)
    best = axis - (uh @ axis)[..., None] * uh
    other = _WORLD_AXES[np.argmin(np.abs(uh), axis=-1)]
    other = other - np.einsum("...i,...i->...", other, uh)[..., None] * uh
    bn = np.sqrt(np.einsum("...i,...i->...", best, best))[..., None]
    chosen = np.where(bn > 1e-6, best, other)
    return chosen / np.maximum(np.sqrt(np.einsum("...i,...i->...", chosen, chosen))[..., None], 1e-300)
