"""Argument checks shared by the Python front ends (the environments, the MPC)."""

from __future__ import annotations

import numpy as np


def unmasked(name: str, v) -> None:
    """Refuse a masked array with masked entries: np.asarray drops the mask, and the hidden
    values would be used."""
    if np.ma.isMaskedArray(v) and np.ma.getmaskarray(v).any():
        raise ValueError(f"{name} has masked (missing) entries: {v!r}")


def real_array(name: str, v, copy: bool = False) -> np.ndarray:
    """v as a float64 array, if it holds real numbers (not bools, strings, complex numbers,
    a ragged nesting or masked entries)."""
    unmasked(name, v)
    try:
        a = np.asarray(v)
    except (TypeError, ValueError):
        a = None
    if a is None or a.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be real numbers, got {v!r}")
    return a.astype(np.float64, copy=copy)
