"""What every reference shares: the check of a vector setting, the paper's amplitudes."""
from __future__ import annotations

import numpy as np

#: The paper's amplitudes (rad) of its three joints (docs/method.md).
PAPER_AMPLITUDE = (0.5, 0.4, 0.3)


def vector(name, value, n=None) -> np.ndarray:
    """``value`` as a finite 1-D array (of n entries when n is given), or a ValueError naming
    the setting."""
    array = np.atleast_1d(np.asarray(value, dtype=float))
    if array.ndim != 1 or (n is not None and array.shape[0] != n):
        raise ValueError(f'{name} must be a list of {n or "joint"} values, got {value!r}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return array
