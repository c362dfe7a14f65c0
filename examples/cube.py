"""The paper's fabricated CUBE with M3 hardware: design, then the whole kit.

    python examples/cube.py [OUT]        # default out/examples/cube

A node at each corner, an edge along each side: 24 scissor units. ``design``
already says where the kit's parts will first meet and how far they fold.
"""

import sys
from pathlib import Path

import linkcad


def main(out="out/examples/cube", samples=32, workers=2):
    out = Path(out)
    d = linkcad.design("cube", size=200, hardware="m3")
    print(f"design: parts meet at alpha {d.collision['alpha']:.4f}; the kit's parts fold to "
          f"{d.linkage.extra['kit_contraction_ratio']:.3f} of their volume")
    d.save(out)
    kit = linkcad.build_kit(d, samples=samples, workers=workers)
    linkcad.write_kit(kit, d, out / "kit", linkage_path=out / "linkage.json")
    print(f"kit: {out / 'kit'}: {len(kit.model.parts)} unique parts; its solids fold to "
          f"{kit.ratio_solids:.3f}")
    return d, kit


if __name__ == "__main__":
    main(*sys.argv[1:2])
