"""Measured convergence rates and orders of error sequences (Lecture §2.3–2.4 figure).

For e_{k+1} ≈ C e_k^q: the order estimate q_k = log(e_{k+1}/e_k) / log(e_k/e_{k−1}), and for linear
convergence the rate r_k = e_{k+1}/e_k.
"""

from __future__ import annotations

import numpy as np

__all__ = ["convergence_orders", "convergence_order", "linear_rate", "settled_below"]


def _sequence(errors: np.ndarray) -> np.ndarray:
    e = np.asarray(errors, dtype=float)
    if e.ndim != 1:
        raise ValueError(f"errors must be a 1-D sequence, got shape {e.shape}")
    return e


def _clean(errors: np.ndarray, floor: float) -> np.ndarray:
    e = _sequence(errors)
    keep = np.flatnonzero(~(e > floor))
    return e[: keep[0]] if len(keep) else e


def convergence_orders(errors: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """q_k = log(e_{k+1}/e_k)/log(e_k/e_{k−1}) for the leading part of the sequence above ``floor``."""
    e = _clean(errors, floor)
    if len(e) < 3:
        return np.array([])
    le = np.log(e)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (le[2:] - le[1:-1]) / (le[1:-1] - le[:-2])


def convergence_order(errors: np.ndarray, floor: float = 1e-12, start_below: float = np.inf) -> float:
    """The last order estimate q_k using only errors in (floor, start_below) — the asymptotic order."""
    e = _clean(errors, floor)
    e = e[np.argmax(e < start_below):] if np.any(e < start_below) else e[:0]
    q = convergence_orders(e)
    return float(q[-1]) if len(q) else float("nan")


def linear_rate(errors: np.ndarray, first: int, last: int) -> float:
    """Geometric-mean rate (e_last/e_first)^(1/(last − first))."""
    e = np.asarray(errors, dtype=float)
    if not 0 <= first < last < len(e):
        raise ValueError(f"need 0 <= first < last < {len(e)}, got {first}, {last}")
    return float((e[last] / e[first]) ** (1.0 / (last - first)))


def settled_below(errors: np.ndarray, threshold: float) -> int | None:
    """The first iteration k from which every error e_k, e_{k+1}, ... of the sequence stays below
    ``threshold`` ("iterations to 1e-3 degree"); None when the last one is not below it."""
    e = _sequence(errors)
    if len(e) == 0 or not e[-1] < threshold:
        return None
    above = np.flatnonzero(~(e < threshold))
    return int(above[-1]) + 1 if len(above) else 0
