"""The paper's fabricated CUBE: design it with M3 hardware, then write its whole kit.

    python examples/cube.py [OUT]        # default out/examples/cube

A node at each corner, an edge along each side: 24 scissor units that fold
to about a fifth of their volume before two joints meet.
"""

import sys
from pathlib import Path

import linkcad


def main(out="out/examples/cube", samples=32, workers=2):
    out = Path(out)
    d = linkcad.design("cube", size=200, hardware="m3")
    print(f"cube: earliest contact at alpha {d.collision['alpha']:.4f}, "
          f"contraction ratio {d.contraction_ratio:.3f}")
    d.save(out)
    kit = linkcad.build_kit(d, samples=samples, workers=workers)
    linkcad.write_kit(kit, d, out / "kit", linkage_path=out / "linkage.json")
    print(f"kit: {out / 'kit'}, {len(kit.model.parts)} unique parts, "
          f"contraction ratio {kit.ratio_solids:.3f} by the solids")
    return d, kit


if __name__ == "__main__":
    main(*sys.argv[1:2])
