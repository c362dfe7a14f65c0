"""A Hoberman-like sphere: the icosidodecahedron graph, 120 scissor units, M3 hardware.

    python examples/sphere.py [OUT]      # default out/examples/sphere

With M3 joints the sphere needs about 400 mm: at 200 mm the hubs' layer
offsets make its parts meet already expanded.
"""

import sys
from pathlib import Path

import linkcad


def main(out="out/examples/sphere", samples=32, workers=2, size=400):
    out = Path(out)
    d = linkcad.design("sphere", size=size, hardware="m3")
    print(f"sphere at {size} mm: earliest contact at alpha {d.collision['alpha']:.4f} "
          f"({d.collision['kind']}), contraction ratio {d.contraction_ratio:.3f}")
    d.save(out)
    kit = linkcad.build_kit(d, samples=samples, workers=workers)
    linkcad.write_kit(kit, d, out / "kit", linkage_path=out / "linkage.json")
    print(f"kit: {out / 'kit'}, {len(kit.model.parts)} unique parts, "
          f"contraction ratio {kit.ratio_solids:.3f} by the solids")
    return d, kit


if __name__ == "__main__":
    main(*sys.argv[1:2])
