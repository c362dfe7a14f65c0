"""A Hoberman-like sphere (the icosidodecahedron, 120 units) at the size its kit folds.

    python examples/sphere.py [OUT]      # default out/examples/sphere

With M3 joints the hubs' layer offsets make the parts meet already expanded
at 200 mm; ``folding_size`` finds the smallest size at which they fold.
"""

import sys
from pathlib import Path

import linkcad


def main(out="out/examples/sphere", samples=32, workers=2):
    size = linkcad.folding_size("sphere", hardware="m3")
    d = linkcad.design("sphere", size=size, hardware="m3")
    print(f"sphere at {size:.0f} mm: the kit's parts fold to "
          f"{d.linkage.extra['kit_contraction_ratio']:.3f}")
    kit = linkcad.build_kit(d, samples=samples, workers=workers)
    folder, _ = d.save(out)
    linkcad.write_kit(kit, d, Path(folder) / "kit", linkage_path=Path(folder) / "linkage.json")
    return d, kit


if __name__ == "__main__":
    main(*sys.argv[1:2])
