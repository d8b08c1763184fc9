"""Action validation shared by the course environments: a clear ValueError instead of silent clipping."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces


def validate_box_action(action, space: spaces.Box) -> np.ndarray:
    """Return ``action`` as a float array of the space's shape, or raise ValueError saying what is wrong."""
    if np.iscomplexobj(action):
        raise ValueError(f"action must be real, got complex {action!r} (numpy would silently drop the imaginary part)")
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action must be a numeric array of shape {space.shape}, got {action!r}") from None
    if a.shape != space.shape:
        if a.size == int(np.prod(space.shape)) and a.ndim <= 1 and len(space.shape) <= 1:
            a = a.reshape(space.shape)
        else:
            raise ValueError(f"action must have shape {space.shape}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action must be finite, got {a}")
    lo, hi = space.low.astype(np.float64), space.high.astype(np.float64)
    tol = 1e-6 * np.maximum(1.0, np.abs(hi - lo))
    if np.any(a < lo - tol) or np.any(a > hi + tol):
        raise ValueError(f"action {a} is outside the action space bounds [{space.low}, {space.high}]")
    return np.clip(a, lo, hi)
