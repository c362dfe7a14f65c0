"""Bill of materials, label sheet and assembly steps, all from the parts model.

Counts come from ``KitModel.instances`` only, the same list that places the
solids in the assembly, so the BOM cannot disagree with the kit.
"""

import csv
import io
from collections import Counter
from xml.sax.saxutils import escape

import numpy as np

from linkcad.errors import LinkcadError

HARDWARE_NAMES = {
    "screw": "socket head cap screw ISO 4762 (thread-forming into hub boss)",
    "bolt": "socket head cap screw ISO 4762",
    "rod": "threaded rod DIN 976, cut to length",
    "nut": "nylon-insert lock nut ISO 10511",
    "washer": "plain washer ISO 7089",
}


def print_note(part):
    """How a printed part goes on the plate (:func:`linkcad.kit.plates.lay_flat`)."""
    if part.kind == "bar":
        c = part.params.get("crank")
        if c is None:
            return "flat"
        return (f"body down; support the raised pad ({c['a1']:.0f} mm long, "
                f"{abs(c['dz']):.1f} mm up; the 60 deg ramp needs none)")
    return "with supports" if part.kind == "hub" else "upright"


def bom_rows(kit, hw):
    """(printed rows, hardware rows, totals) as lists of dicts."""
    counts = Counter(i.label for i in kit.model.instances)
    printed, hardware = [], []
    for label, part in kit.model.parts.items():
        if counts[label] != part.quantity:
            raise LinkcadError(f"{counts[label]} instances of a part counted {part.quantity} times",
                               item=label, fix="report this with the linkage.json")
        if part.printed:
            vol = float(kit.solids[label].volume) / 1000.0  # cm^3
            size = np.sort(kit.meshes[label].extents)[::-1]
            printed.append({"label": label, "kind": part.kind, "quantity": counts[label],
                            "volume_cm3": round(vol, 3),
                            "mass_g": round(vol * hw.density, 2),
                            "size_mm": " x ".join(f"{x:.1f}" for x in size),
                            "print": print_note(part)})
        else:
            hardware.append({"label": label, "kind": part.kind, "quantity": counts[label],
                             "description": f"M{hw.bolt_diameter:g} {HARDWARE_NAMES[part.kind]}"
                             + (f", {part.params['length']:g} mm" if "length" in part.params
                                else "")})
    totals = {"printed_parts": sum(r["quantity"] for r in printed),
              "hardware_items": sum(r["quantity"] for r in hardware),
              "mass_g": round(sum(r["mass_g"] * r["quantity"] for r in printed), 1),
              "material": hw.material}
    return printed, hardware, totals


def bom_csv(kit, hw):
    printed, hardware, totals = bom_rows(kit, hw)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["section", "label", "kind", "quantity", "volume_cm3", "mass_g", "size_mm",
                "description", "print"])
    for r in printed:
        w.writerow(["printed", r["label"], r["kind"], r["quantity"], r["volume_cm3"],
                    r["mass_g"], r["size_mm"], hw.material, r["print"]])
    for r in hardware:
        w.writerow(["hardware", r["label"], r["kind"], r["quantity"], "", "", "",
                    r["description"]])
    w.writerow(["total", "", "", totals["printed_parts"] + totals["hardware_items"], "",
                totals["mass_g"], "", f"{totals['printed_parts']} printed, "
                f"{totals['hardware_items']} hardware"])
    return buf.getvalue()


def bom_md(kit, hw):
    printed, hardware, totals = bom_rows(kit, hw)
    lines = ["# Bill of materials", "",
             f"Printed in {hw.material} ({hw.density:g} g/cm^3): "
             f"{totals['printed_parts']} parts, {totals['mass_g']} g. "
             f"Hardware: {totals['hardware_items']} items.", "",
             "## Printed parts", "",
             "| label | kind | qty | volume cm^3 | mass g | size mm | print |",
             "|---|---|---|---|---|---|---|"]
    lines += [f"| {r['label']} | {r['kind']} | {r['quantity']} | {r['volume_cm3']} | "
              f"{r['mass_g']} | {r['size_mm']} | {r['print']} |" for r in printed]
    lines += ["", "## Hardware", "", "| label | qty | description |", "|---|---|---|"]
    lines += [f"| {r['label']} | {r['quantity']} | {r['description']} |" for r in hardware]
    return "\n".join(lines) + "\n"


def labels_svg(kit, hw=None, cols=6, w=60.0, h=22.0):
    """A printable sheet (mm): one tag per printed part type with its quantity; spacers
    (too small to engrave) and hubs with no room for a label get bag tags."""
    from linkcad.kit.solids import engraved

    tags = []
    for label, part in kit.model.parts.items():
        if not part.printed:
            continue
        extra = f"spacer {part.params['length']:.2f} mm - bag" if part.kind == "spacer" \
            else f"{part.kind} (engraved)" if engraved(part, hw) else f"{part.kind} - bag"
        tags.append((label, f"x{part.quantity}  {extra}"))
    rows = (len(tags) + cols - 1) // cols
    W, H = cols * w + 10, rows * h + 10
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}mm" height="{H}mm" '
           f'viewBox="0 0 {W} {H}" font-family="DejaVu Sans, sans-serif">']
    for k, (label, text) in enumerate(tags):
        x, y = 5 + (k % cols) * w, 5 + (k // cols) * h
        out.append(f'<rect x="{x}" y="{y}" width="{w - 2}" height="{h - 2}" fill="none" '
                   f'stroke="black" stroke-width="0.3"/>')
        out.append(f'<text x="{x + 3}" y="{y + 10}" font-size="8" font-weight="bold">'
                   f'{escape(label)}</text>')
        out.append(f'<text x="{x + 3}" y="{y + 17}" font-size="3.5">{escape(text)}</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def assembly_md(kit, linkage):
    """Steps in a workable order: scissor units (hinges), edges (mid tracks), nodes (hubs)."""
    m = kit.model
    bar_label = {i.moves_with["bar"]: i.label for i in m.instances if "bar" in i.moves_with}
    hw_at = {}
    for i in m.instances:
        if i.joint >= 0:
            hw_at.setdefault(i.joint, Counter())[i.label] += 1

    def items(ji):
        return ", ".join(f"{n} x {lab}" for lab, n in sorted(hw_at.get(ji, {}).items()))

    def bars(j):
        order = np.argsort(-np.asarray(j.z)) if j.z else range(len(j.bars))
        return ", ".join(f"bar {j.bars[k]} ({bar_label[j.bars[k]]})" for k in order)

    lines = ["# Assembly", "",
             "Bars are listed top to bottom along each bolt (head side first). "
             "Tighten lock nuts only until the stack has no axial play left; the bars must "
             "turn freely.", ""]
    step = 0
    groups = [("Scissor units: one bolt through the two bars at each hinge", "hinge", "stack"),
              ("Edges: join the two units of each graph edge at its mid-track endpoints",
               "endpoint", "stack"),
              ("Nodes: screw each bar end onto its hub pin (one screw and washer per pin)",
               "endpoint", "hub")]
    for title, at, kind in groups:
        lines += [f"## {title}", ""]
        for ji, j in enumerate(m.joints):
            if j.at[0] != at or j.kind != kind:
                continue
            step += 1
            if at == "hinge":
                where = f"hinge {j.at[1]} (unit {int(np.flatnonzero(linkage.unit_hinge == j.at[1])[0])})"
            else:
                where = f"track {j.at[1]} side {'+' if j.at[2] > 0 else '-'}"
            lines.append(f"{step}. {where}: {bars(j)}; {items(ji)}")
        lines.append("")
    free = [j for j in m.joints if j.kind == "free"]
    if free:
        lines += [f"Free bar ends (no hardware): {len(free)}", ""]
    return "\n".join(lines)
