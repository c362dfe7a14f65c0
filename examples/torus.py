"""A torus (genus 1, like the paper's BOB), designed at the size its kit folds.

    python examples/torus.py [OUT]       # default out/examples/torus

The built-in torus's inner ring has narrow gaps between its units: with M3
hubs its own 6 x 4 grid's kit folds only from about 780 mm, which
``folding_size`` finds (a design at a smaller size takes the torus's 7 x 3 grid
instead); the kit stage then checks that every printed part fits the build
plate (the preset's ``[print] plate``) and says which does not.
"""

import sys
from pathlib import Path

import linkcad


def main(out="out/examples/torus", samples=32, workers=2):
    size = linkcad.folding_size("torus", hardware="m3")
    d = linkcad.design("torus", size=size, hardware="m3")
    print(f"torus at {size:.0f} mm: the kit's parts fold to "
          f"{d.linkage.extra['kit_contraction_ratio']:.3f}")
    kit = linkcad.build_kit(d, samples=samples, workers=workers)
    folder, _ = d.save(out)
    linkcad.write_kit(kit, d, Path(folder) / "kit", linkage_path=Path(folder) / "linkage.json")
    return d, kit


if __name__ == "__main__":
    main(*sys.argv[1:2])
