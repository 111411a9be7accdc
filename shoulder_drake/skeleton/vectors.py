"""Row-wise 3-vector arithmetic shared by the skeleton's frames and the muscles' forces.

>>> import numpy as np
>>> cross3(np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]])).tolist()
[[0.0, 0.0, 1.0]]
"""

from __future__ import annotations

import numpy as np


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (..., 3) arrays (broadcast), float64: ``np.cross``'s products and differences
    in its order, so bit for bit its result on float64 vectors, without its per-call axis handling, which
    costs more than the arithmetic on a few vectors.

    Raises:
        ValueError: the last axis of ``a`` or ``b`` is not 3.
    """
    if a.shape[-1:] != (3,) or b.shape[-1:] != (3,):
        raise ValueError(f"cross3 needs 3-vectors on the last axis, got shapes {a.shape} and {b.shape}")
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out
