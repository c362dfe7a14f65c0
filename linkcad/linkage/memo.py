"""A cache of derived arrays keyed on the exact bytes of their inputs.

An optimiser asks the same question (a unit's direction, a node's units, a bar's
crank) of one sample's linkage many times, and of an unchanged topology across
samples; the answers are kept read-only, so that a caller that writes into one
fails loudly instead of corrupting the next sample's.
"""

import numpy as np

_MEMO = {}


def memo(name, arrays, make, extra=()):
    """``make()``, kept (read-only) for the exact bytes of ``arrays`` (and the hashable
    ``extra``): an optimiser asks the same question of one sample's linkage many times,
    and of unchanged topology."""
    key = (name, extra) + tuple(np.ascontiguousarray(a).tobytes() for a in arrays)
    out = _MEMO.get(key)
    if out is None:
        if len(_MEMO) > 256:
            _MEMO.clear()
        out = make()
        for a in out if isinstance(out, tuple) else (out,):
            a.flags.writeable = False
        _MEMO[key] = out
    return out
