"""Small vector helpers shared by the stages (below all of them).

``np.cross`` moves axes and checks shapes on every call (60-90 us on a few hundred
rows); an optimiser asks for thousands of row-wise cross products a second.
"""

import numpy as np


def cross(a, b):
    """Row-wise cross product of (..., 3) arrays (broadcast), as ``np.cross``.

    Parameters
    ----------
    a, b : (..., 3) float

    Returns
    -------
    (..., 3) float
    """
    a, b = np.asarray(a), np.asarray(b)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
