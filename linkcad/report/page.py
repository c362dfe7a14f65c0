"""``report.html`` for a run directory: pictures, the paper's Table 1, the kit.

Reads what the stages wrote (graph.json, linkage.json, design/, parts.json)
and writes ``report.html`` beside them with its pictures in ``report/``
(PNG renders, a deployment GIF, a GLB, the volume plot). The HTML comes from
the Jinja2 template ``templates/report.html.j2``.
"""

import csv
import io
import json
import time
from pathlib import Path

import numpy as np

from linkcad.files import read_json
from linkcad.kit.export import fingerprint, read_parts
from linkcad.linkage.model import read_linkage
from linkcad.presets import templates_dir

VIEW_SIZE = (800, 600)
GIF_SIZE = (480, 360)


def _mesh(run):
    from linkcad.runs import load_surface

    try:
        return load_surface(run / "graph.json")
    except Exception:  # a report without the surface is still a report
        return None


def table(run):
    """The paper's Table 1 row for this run (and timings), from the stage files."""
    lk = read_json(run / "linkage.json")
    s = lk.get("summary", {})
    optimised = "original_contraction_ratio" in lk
    kit = read_parts(run / "kit" / "parts.json") if (run / "kit" / "parts.json").is_file() else None
    timings = {"design": lk.get("timings_s", {}).get("design")}
    if optimised:
        timings["optimize"] = lk.get("optimize", {}).get("elapsed_s")
    if "deform" in lk:
        timings["deform"] = lk["deform"].get("elapsed_s")
    if kit:
        timings["kit"] = kit.get("seconds")
    return {
        "nodes": s.get("nodes"), "edges": s.get("edges"), "scissor_units": s.get("scissor_units"),
        "joints": s.get("joints"),
        "original": lk["original_contraction_ratio"] if optimised else lk.get("contraction_ratio"),
        "repositioned": lk.get("contraction_ratio") if optimised else None,
        "deformed": lk.get("deformed_contraction_ratio"),
        "kit": (kit or {}).get("contraction_ratio", {}).get("solids"),
        "timings_s": timings,
    }


def bending(lk):
    """What ``linkcad deform`` (paper 5.3) gained, from linkage.json's fields, or None.

    Returns
    -------
    dict or None
        ``straight_alpha``, ``straight_ratio`` (the straight thick bars' end),
        ``bent_alpha``, ``bent_ratio``, ``gain`` (1 - bent / straight ratio),
        ``bars`` (bent), ``max_deviation_mm``, the solve's ``stop`` and
        ``straight_kit`` (the straight bars' kit ratio by design's model, which
        the bent kit's solids answer to) and ``kept_straight`` (the bend got no
        further than straight bars, which the kit then keeps).
    """
    d = lk.get("deform")
    if not d or lk.get("straight_contraction_ratio") is None:
        return None
    r0, r1 = lk["straight_contraction_ratio"], lk.get("deformed_contraction_ratio")
    bent = sum(1 for b in lk.get("bars", []) if isinstance(b, dict) and b.get("polyline"))
    return {"straight_alpha": lk.get("thick_collision_alpha"), "straight_ratio": r0,
            "bent_alpha": lk.get("deformed_alpha"), "bent_ratio": r1,
            "gain": None if r1 is None or not r0 else 1.0 - r1 / r0, "bars": bent,
            "max_deviation_mm": d.get("max_deviation_mm"), "stop": d.get("stop", ""),
            "straight_kit": lk.get("straight_kit_contraction_ratio"),
            "kept_straight": bool(d.get("kept_straight"))}


def _bom_table(path):
    """(header, rows) of the kit's bom.csv, for an HTML table."""
    if not path.is_file():
        return [], []
    rows = list(csv.reader(io.StringIO(path.read_text())))
    return (rows[0], rows[1:]) if rows else ([], [])


def write_report(run, progress=None):
    """Render the pictures and write ``run/report.html``; returns its path and seconds."""
    from jinja2 import Environment, FileSystemLoader, select_autoescape

    from linkcad.report import render

    t0 = time.perf_counter()
    run = Path(run)
    out = run / "report"
    out.mkdir(exist_ok=True)
    link = read_linkage(run / "linkage.json")
    mesh = _mesh(run)
    lo, hi = link.alpha_range
    coll = link.extra.get("collision", {}) or {}
    a_coll = coll.get("alpha")
    a_end = a_coll if a_coll is not None else lo
    images = []

    def pic(name, caption, fn, *args, **kw):
        fn(out / name, *args, **kw)
        images.append({"file": f"report/{name}", "caption": caption})
        if progress:
            progress(name)

    for view in ("three_quarter", "front", "side"):
        pic(f"expanded_{view}.png", f"expanded (alpha {hi:.3f}), {view.replace('_', ' ')} view",
            render.render_view, link, hi, mesh, view, VIEW_SIZE)
    pic("contracted.png", f"most contracted without collision (alpha {a_end:.3f})",
        render.render_view, link, a_end, mesh, "three_quarter", VIEW_SIZE)
    marks = [("earliest collision" if a_coll is not None else "alpha_min", a_end)]
    if (run / "design" / "linkage.json").is_file():
        orig = read_linkage(run / "design" / "linkage.json")
        oa = (orig.extra.get("collision") or {}).get("alpha")
        pic("original.png", "original design, expanded", render.render_view, orig,
            orig.alpha_range[1], mesh, "three_quarter", VIEW_SIZE)
        marks.insert(0, ("original design", oa if oa is not None else orig.alpha_range[0]))
    if link.polylines:
        marks.append(("bent bars", link.extra.get("deformed_alpha")))
    alphas = np.cos(np.linspace(2 * np.arccos(hi), 2 * np.arccos(a_end), 16) / 2)
    pic("deploy.gif", "deployment, expanded to most contracted", render.animate, link, alphas,
        GIF_SIZE)
    pic("volume.png", "bounding-box volume against alpha", render.volume_plot, link, marks)
    render.export_glb(out / "linkage.glb", link, hi)
    extra = []
    if (run / "history.png").is_file():
        extra.append({"file": "history.png", "caption": "annealing history"})
    kit = None
    if (run / "kit" / "parts.json").is_file():
        kit = read_parts(run / "kit" / "parts.json")
        kit["bom_header"], kit["bom_rows"] = _bom_table(run / "kit" / "bom.csv")
        kit["stale"] = kit.get("linkage_fingerprint") not in (None, fingerprint(link))
        kit["labels"] = "kit/labels.svg"
        kit["renders"] = []
        a_lo = (kit.get("alpha_range") or [hi])[0]
        for name, a in (("kit_expanded.png", hi), ("kit_contracted.png", a_lo)):
            render.render_kit(out / name, run / "kit", link, a, VIEW_SIZE,
                              title=f"kit at alpha {a:.3f}")
            kit["renders"].append({"file": f"report/{name}", "caption": f"kit at alpha {a:.3f}"})
    row = table(run)
    env = Environment(loader=FileSystemLoader(str(templates_dir())),
                      autoescape=select_autoescape(["html", "j2"]))
    html = env.get_template("report.html.j2").render(
        run=run.name, row=row, images=images, extra=extra, kit=kit,
        bending=bending(read_json(run / "linkage.json")),
        linkage=link.extra, alpha_range=[float(lo), float(hi)], glb="report/linkage.glb",
        thicken=read_json(run / "graph.json").get("thicken"),
        generated=time.strftime("%Y-%m-%d %H:%M"))
    tmp = run / ".report.html.tmp"
    tmp.write_text(html)
    tmp.replace(run / "report.html")
    seconds = time.perf_counter() - t0
    (out / "timing.json").write_text(json.dumps({"seconds": round(seconds, 2),
                                                 "units": int(link.n_units)}))
    return run / "report.html", seconds
