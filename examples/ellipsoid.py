"""The sphere's graph on an ellipsoid (1 : 0.85 : 0.7), repositioned, then its kit.

    python examples/ellipsoid.py [OUT] [SAMPLES]   # default out/examples/ellipsoid, 300

Off a sphere the tracks leave the surface normals to stay coplanar;
``reposition`` (paper 5.2) moves nodes and track lengths so that the kit's
parts fold further, and never writes a result worse than the start.
"""

import sys
from pathlib import Path

import linkcad


def main(out="out/examples/ellipsoid", samples=300, workers=2, kit_samples=32):
    size = linkcad.folding_size("ellipsoid", hardware="m3")
    d = linkcad.design("ellipsoid", size=size, hardware="m3")
    r = linkcad.reposition(d, samples=int(samples), seed=1)
    print(f"ellipsoid at {size:.0f} mm: the kit's parts fold to "
          f"{d.linkage.extra['kit_contraction_ratio']:.3f}, repositioned "
          f"{r.linkage.extra['kit_contraction_ratio']:.3f}")
    kit = linkcad.build_kit(r, samples=kit_samples, workers=workers)
    folder, _ = r.save(out)
    linkcad.write_kit(kit, r, Path(folder) / "kit", linkage_path=Path(folder) / "linkage.json")
    return r, kit


if __name__ == "__main__":
    main(*sys.argv[1:3])
