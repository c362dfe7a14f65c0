"""Headless pictures of a linkage: views, deployment GIF, volume plot, GLB.

matplotlib (Agg backend, no display) draws the mesh as a light surface and
the bars as lines; trimesh writes the GLB. Sizes are in pixels.
"""

import numpy as np

VIEWS = {"three_quarter": (24, -58), "front": (0, -90), "side": (0, 0)}
BAR = "#e8710a"
MESH = "#9aa7b8"
RENDER_FACES = 3000  # mesh faces drawn (decimated): a picture, not the geometry


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def bar_segments(linkage, alpha):
    """Bar centrelines at alpha as segments (S, 2, 3), mm (polylines when bent)."""
    if not linkage.polylines:
        p = linkage.bar_points(alpha)
        return np.concatenate([p[:, :2], p[:, 1:]], axis=0)
    from linkcad.linkage.motion import bar_motion

    M = bar_motion(linkage, linkage.alpha_range[1], alpha)
    p = linkage.bar_points(alpha)
    segs = []
    for b in range(linkage.n_bars):
        if b in linkage.polylines:
            q = np.asarray(linkage.polylines[b]) @ M[b, :3, :3].T + M[b, :3, 3]
            segs.append(np.stack([q[:-1], q[1:]], axis=1))
        else:
            segs.append(np.stack([p[b, :2], p[b, 1:]], axis=0))
    return np.concatenate(segs, axis=0)


def _light_mesh(mesh):
    if len(mesh.faces) <= RENDER_FACES:
        return mesh
    try:
        return mesh.simplify_quadric_decimation(face_count=RENDER_FACES)
    except Exception:  # decimation is cosmetic here
        return mesh


def _frame(ax, lo, hi):
    c, r = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) * 1.05
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()


def render_view(path, linkage, alpha, mesh=None, view="three_quarter", size=(800, 600),
                title=None, bounds=None):
    """One PNG of the linkage at alpha (and the mesh), ``size`` pixels."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    plt = _plt()
    fig = plt.figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    ax = fig.add_axes([0, 0, 1, 1], projection="3d")
    segs = bar_segments(linkage, alpha)
    if mesh is not None:
        m = _light_mesh(mesh)
        ax.add_collection3d(Poly3DCollection(m.vertices[m.faces], facecolor=MESH,
                                             edgecolor="none", alpha=0.18))
    ax.add_collection3d(Line3DCollection(segs, colors=BAR, linewidths=1.4))
    if bounds is None:
        pts = segs.reshape(-1, 3) if mesh is None else np.vstack([segs.reshape(-1, 3),
                                                                  mesh.bounds])
        bounds = (pts.min(0), pts.max(0))
    _frame(ax, *bounds)
    ax.view_init(*VIEWS[view])
    if title:
        fig.text(0.02, 0.96, title, fontsize=11, va="top")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def animate(path, linkage, alphas, size=(480, 360), fps=12):
    """Deployment GIF over ``alphas`` (expanded first), bounds of the expanded state."""
    from matplotlib.animation import FuncAnimation, PillowWriter
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    plt = _plt()
    fig = plt.figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    ax = fig.add_axes([0, 0, 1, 1], projection="3d")
    first = bar_segments(linkage, alphas[0]).reshape(-1, 3)
    _frame(ax, first.min(0), first.max(0))
    ax.view_init(*VIEWS["three_quarter"])
    lines = Line3DCollection(bar_segments(linkage, alphas[0]), colors=BAR, linewidths=1.2)
    ax.add_collection3d(lines)
    label = fig.text(0.02, 0.96, "", fontsize=9, va="top")
    seq = list(alphas) + list(alphas[::-1])

    def update(k):
        lines.set_segments(bar_segments(linkage, seq[k]))
        label.set_text(f"alpha = {seq[k]:.3f}")
        return lines, label

    FuncAnimation(fig, update, frames=len(seq)).save(path, writer=PillowWriter(fps=fps),
                                                    dpi=100)
    plt.close(fig)


def volume_plot(path, linkage, marks, size=(800, 450), history=None):
    """Bounding-box volume of the joints against alpha, with collision marks.

    ``marks``: list of (label, alpha) drawn as points on the curve.
    """
    plt = _plt()
    lo, hi = linkage.alpha_range
    a = np.linspace(lo, hi, 200)
    v = linkage.bbox_volume(a) / 1e6
    fig, ax = plt.subplots(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    ax.plot(a, v, color=BAR, label="joints' bounding box")
    for k, (name, alpha) in enumerate(marks):
        if alpha is not None:
            ax.plot([alpha], [linkage.bbox_volume(alpha) / 1e6], "o", ms=7,
                    color=f"C{k}", label=f"{name}: alpha {alpha:.3f}")
    ax.set_xlabel("alpha = cos(theta / 2)")
    ax.set_ylabel("volume, litres (10^6 mm^3)")
    top = ax.secondary_xaxis("top", functions=(lambda x: np.degrees(2 * np.arccos(
        np.clip(x, -1, 1))), lambda t: np.cos(np.radians(t) / 2)))
    top.set_xlabel("theta, deg")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def export_glb(path, linkage, alpha, radius=1.5):
    """The linkage at alpha as a GLB: one thin cylinder per bar segment."""
    import trimesh

    parts = []
    for a, b in bar_segments(linkage, alpha):
        if np.linalg.norm(b - a) > 1e-9:
            parts.append(trimesh.creation.cylinder(radius=radius, segment=[a, b], sections=8))
    mesh = trimesh.util.concatenate(parts)
    mesh.visual.face_colors = [232, 113, 10, 255]
    trimesh.Scene(mesh).export(str(path))


def render_kit(path, kit_dir, linkage, alpha, size=(800, 600), faces=120, title=None):
    """The printed parts of a kit (from its STLs, decimated) posed at alpha."""
    import trimesh
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from linkcad.kit.export import read_parts

    doc = read_parts(kit_dir / "parts.json")
    kinds = {p["label"]: p for p in doc["parts"]}
    light = {}
    for label, p in kinds.items():
        if p.get("printed") and p.get("stl"):
            m = trimesh.load(str(kit_dir / p["stl"]), force="mesh")
            if len(m.faces) > faces:
                try:
                    m = m.simplify_quadric_decimation(face_count=faces)
                except Exception:  # cosmetic
                    pass
            light[label] = m
    from linkcad.kit.parts import poses as part_poses

    inst = [i for i in doc["instances"] if i["label"] in light]
    poses = part_poses([np.reshape(i["placement"], (4, 4)) for i in inst],
                       [i["moves_with"] for i in inst], linkage, doc["alpha_max"], alpha)
    polys, colours = [], []
    for ins, T in zip(inst, poses):
        m = light[ins["label"]]
        v = m.vertices @ T[:3, :3].T + T[:3, 3]
        polys.append(v[m.faces])
        colours += [BAR if kinds[ins["label"]]["kind"] == "bar" else "#3a6ea5"] * len(m.faces)
    polys = np.concatenate(polys)
    plt = _plt()
    fig = plt.figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    ax = fig.add_axes([0, 0, 1, 1], projection="3d")
    ax.add_collection3d(Poly3DCollection(polys, facecolors=colours, edgecolor="none"))
    pts = polys.reshape(-1, 3)
    _frame(ax, pts.min(0), pts.max(0))
    ax.view_init(*VIEWS["three_quarter"])
    if title:
        fig.text(0.02, 0.96, title, fontsize=11, va="top")
    fig.savefig(path, dpi=100)
    plt.close(fig)
