"""Which layers the kit is built on (linkcad.kit.build.best_stacking)."""

import numpy as np
from conftest import builtin_linkage

import linkcad.kit.build as kb
from linkcad.linkage.layers import stacking
from linkcad.presets import load_hardware

HW = load_hardware("m3")


def test_the_kit_keeps_the_layers_whose_parts_fold_to_the_smallest_ratio(monkeypatch):
    """Layers whose first contact is lower (they fold further in alpha) but whose parts
    fill a larger box lose to layers that contract further by volume, the measure the
    user reads (a generated potato's max-cut layers reached alpha_min at 0.483, its
    recorded layers 0.459 at alpha 0.655); equal ratios keep the first, the design's."""
    from copy import deepcopy

    lk = deepcopy(builtin_linkage("cube"))
    lo = kb.model_floor(lk, HW)
    alt = np.where(np.arange(lk.n_tracks) % 2 == 0, 1.0, -1.0)  # recorded: alternating
    lk.extra["layers"] = {"chirality": alt.tolist(),
                          "D": stacking(lk, HW, chirality=alt).D.tolist()}
    real = kb._thick_contact
    seen = []

    def scored(values):
        def fake(linkage, hw, chi, st, lo_):
            seen.append(np.asarray(chi, float).copy())
            real(linkage, hw, chi, st, lo_)  # (the real call still runs)
            return values[len(seen) - 1]
        return fake

    def layers(chi):
        return stacking(lk, HW, chirality=chi).z_rows

    # the recorded layers stop higher in a smaller box; uniform and max-cut reach alpha_min
    monkeypatch.setattr(kb, "_thick_contact",
                        scored([(lo + 0.1, 0.40), (lo, 0.50), (lo, 0.50)]))
    model = kb.best_stacking(lk, HW, lo)[0]
    assert len(seen) == 3 and np.array_equal(seen[0], alt) and np.all(seen[1] == 1)
    assert np.array_equal(model.stacking.z_rows, layers(alt))
    assert not np.array_equal(layers(alt), layers(seen[1]))

    seen.clear()  # uniform contracts further: it wins, though it stops higher
    monkeypatch.setattr(kb, "_thick_contact",
                        scored([(lo, 0.45), (lo + 0.1, 0.40), (lo, 0.45)]))
    assert np.array_equal(kb.best_stacking(lk, HW, lo)[0].stacking.z_rows, layers(seen[1]))

    seen.clear()  # a tie: the first, the design's recorded layers, is kept
    monkeypatch.setattr(kb, "_thick_contact",
                        scored([(lo + 0.1, 0.40), (lo, 0.40), (lo, 0.40)]))
    assert np.array_equal(kb.best_stacking(lk, HW, lo)[0].stacking.z_rows, layers(alt))
