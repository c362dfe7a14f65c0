"""``linkcad bench kit --meshes``: the table a maker wants, one row per shape.

For every built-in, every mesh in ``../shared/meshes`` and the shapes of
:mod:`linkcad.bench.made_meshes` (``made-*``: CAD tessellations, a flat shape, a
character) at one size (400 mm by default), what ``linkcad build MESH --size 400``
gives: nodes, the narrowest gap between units around a node's track, the ratio
design predicted for the kit's parts, the samples ``build``'s default ``--optimize auto`` anneals a design that
folds less than 30% with (:func:`linkcad.optimize.objective.rescue_samples`), whether a
kit was built (or why not), the ratio predicted for the kit that is built and
the ratio its solids reach, the parts and hardware counts, whether every STL is
watertight, and the time.
A row whose solids ratio strays more than 10% from the prediction, or whose
kit is built with a non-watertight part, is a bug: the bench then exits 1.
"""

import time
from pathlib import Path

import numpy as np

HEADER = (f"{'shape':12} {'size':>5} {'nodes':>5} {'min deg':>7} {'designed':>8} {'anneal':>6} "
          f"{'kit':>4} {'predicted':>9} {'solids':>7} {'printed':>7} {'hardware':>8} "
          f"{'tight':>5} {'s':>6}  why not")
TOLERANCE = 0.10  # solids ratio against the predicted one, relative


def shapes(meshes):
    """(name, spec) of the built-ins and the shared meshes (a mesh named like a built-in
    is ``NAME.obj``)."""
    from linkcad.graph.shapes import shape_names

    out = [(n, n) for n in shape_names()]
    folder = Path(meshes)
    files = sorted(folder.glob("*.obj")) if folder.is_dir() else []
    # a mesh named like a built-in keeps its suffix ("cube.obj"), so rows and --shapes differ
    out += [(p.name if p.stem in shape_names() else p.stem, str(p)) for p in files]
    return out


def narrowest(linkage, graph):
    """The smallest gap between neighbouring units around a node's track, deg (what a
    flat-plate hub must clear, :func:`linkcad.linkage.nodes.hub_gaps`)."""
    from linkcad.linkage.nodes import hub_gaps, node_units

    g = hub_gaps(linkage, node_units(linkage))
    g = g[np.isfinite(g)]
    return float(np.degrees(g.min())) if g.size else float("nan")


def one(name, spec, size, samples, workers):
    """The row of one shape (never raises for the shape's own failure: says why)."""
    import warnings

    import linkcad
    from linkcad.errors import LinkcadError
    from linkcad.optimize.objective import RESCUE_CHAINS, rescue_samples

    t0 = time.perf_counter()
    row = {"shape": name, "size_mm": size, "nodes": None, "min_angle_deg": None, "kit": False,
           "designed": None, "annealed_samples": 0, "predicted": None, "solids": None,
           "printed": None, "hardware": None,
           "watertight": None, "seconds": None, "why_not": "", "thicken_mm": None}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = linkcad.design(spec, size=size, hardware="m3")
        row["nodes"] = int(len(d.graph.nodes))
        row["thicken_mm"] = d.meta.get("thicken")  # limbs too thin: designed offset outwards
        row["min_angle_deg"] = narrowest(d.linkage, d.graph)
        row["designed"] = row["predicted"] = d.linkage.extra.get("kit_contraction_ratio")
        n = rescue_samples(d.linkage)
        if n > 0:  # as build's --optimize auto (its --min-dihedral 30 too)
            d = linkcad.reposition(d, samples=n, seed=0, min_dihedral=30.0,
                                   chains=RESCUE_CHAINS, workers=workers)
            row["annealed_samples"] = n
            row["predicted"] = d.linkage.extra.get("kit_contraction_ratio")
        kit = linkcad.build_kit(d, samples=samples, workers=workers)
    except LinkcadError as exc:
        row["why_not"] = str(exc)
        row["seconds"] = time.perf_counter() - t0
        return row
    m = kit.model
    row.update(kit=not kit.flagged, solids=kit.ratio_solids,
               printed=int(sum(p.quantity for p in m.parts.values() if p.printed)),
               hardware=int(sum(p.quantity for p in m.parts.values() if not p.printed)),
               watertight=bool(all(mesh.is_watertight for mesh in kit.meshes.values())),
               why_not="; ".join(kit.messages))
    row["seconds"] = time.perf_counter() - t0
    return row


def disagreements(row):
    """Why a row is a bug (empty: none)."""
    bad = []
    if row["kit"] and row["watertight"] is False:
        bad.append("a part's mesh is not watertight")
    if row["solids"] is not None and row["predicted"] is not None and \
            abs(row["solids"] - row["predicted"]) > TOLERANCE * row["predicted"]:
        bad.append(f"solids {row['solids']:.3f} vs predicted {row['predicted']:.3f}")
    return bad


def format_row(r):
    f = lambda v, spec: "-" if v is None else format(v, spec)  # noqa: E731
    return (f"{r['shape']:12} {r['size_mm']:5.0f} {f(r['nodes'], '5d')} "
            f"{f(r['min_angle_deg'], '7.1f')} {f(r['designed'], '8.3f')} "
            f"{f(r['annealed_samples'], '6d')} {'yes' if r['kit'] else 'no':>4} "
            f"{f(r['predicted'], '9.3f')} {f(r['solids'], '7.3f')} {f(r['printed'], '7d')} "
            f"{f(r['hardware'], '8d')} {f(r['watertight'], '>5')} {f(r['seconds'], '6.0f')}  "
            + (f"thickened {r['thicken_mm']:g} mm; " if r.get("thicken_mm") else "")
            + f"{r['why_not'][:90]}")


def bench_kit_meshes(size=400.0, meshes="../shared/meshes", only=None, samples=32, workers=2):
    """Rows for every shape; prints each as it comes."""
    import tempfile

    from linkcad.bench.made_meshes import write_made_shapes

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, spec in shapes(meshes) + write_made_shapes(tmp):
            if only and name not in only:
                continue
            r = one(name, spec, size, samples, workers)
            r["disagrees"] = disagreements(r)
            print(format_row(r) + ("  BUG: " + "; ".join(r["disagrees"]) if r["disagrees"] else ""),
                  flush=True)
            rows.append(r)
    ratios = [r["solids"] for r in rows if r["kit"] and r["solids"] is not None]
    if ratios:
        print(f"kits: {sum(r['kit'] for r in rows)} of {len(rows)}; median solids ratio "
              f"{float(np.median(ratios)):.3f}", flush=True)
    return rows
