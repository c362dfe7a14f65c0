"""The design stage: a validated graph on a surface -> a linkage (paper 4).

Pure: no files, no printing. :mod:`linkcad.cli` reads and writes around it.
"""

import numpy as np

from linkcad.graph.model import validate_graph
from linkcad.graph.tracks import default_lengths, expanding_directions
from linkcad.linkage.mechanics import alpha_range
from linkcad.linkage.model import build_linkage
from linkcad.presets import to_data
from linkcad.surface.mesh import surface_normals


def design_linkage(mesh, graph, hardware, max_valence=4, surface_tol=None,
                   allow_components=False, source="graph.json", normals=None, suggest_size=True):
    """Turn a linkage graph on a mesh into a deployable linkage.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Prepared surface, mm.
    graph : linkcad.graph.LinkageGraph
    hardware : linkcad.presets.Hardware or None
        Sets the mechanical alpha range; None for ideal joints ([0, 1]).
    normals : (n, 3) float, optional
        Surface normals at the graph's nodes, for a caller that keeps its
        nodes on the surface (the editor): the nodes are then validated but
        not projected again.
    suggest_size : bool
        When the hardware leaves no range of motion, search the scale that
        would (the error's fix); False skips that search (live previews).

    Returns
    -------
    linkage : linkcad.linkage.Linkage
        With ``alpha_range`` and, in ``extra``, the design summary.
    graph : linkcad.graph.LinkageGraph
        The validated graph (nodes on the surface, L filled in).
    """
    graph = validate_graph(graph, mesh if normals is None else None, max_valence=max_valence,
                           surface_tol=surface_tol, allow_components=allow_components,
                           source=source)
    if normals is None:
        normals = surface_normals(mesh, graph.nodes)
    n, info = expanding_directions(graph.nodes, graph.edges, normals)
    L = graph.L if graph.L is not None else default_lengths(graph.nodes, graph.edges)
    linkage = build_linkage(graph.nodes, graph.edges, n, L)
    linkage.alpha_range = np.array(alpha_range(linkage, hardware, suggest=suggest_size,
                                               model_size=float(mesh.extents.max())))
    graph.L = np.asarray(L, float)
    linkage.extra.update({
        "hardware": hardware.name if hardware is not None else None,
        "hardware_spec": to_data(hardware) if hardware is not None else None,
        "coplanarity_residual": info["max_residual"],
        "max_normal_angle_deg": info["max_normal_angle_deg"],
        "summary": summary(linkage, graph),
    })
    return linkage, graph


def summary(linkage, graph):
    """Counts in the paper's Table 1 vocabulary, plus the alpha range."""
    return {"nodes": int(len(graph.nodes)), "edges": int(len(graph.edges)),
            "scissor_units": int(linkage.n_units), "bars": int(linkage.n_bars),
            "tracks": int(linkage.n_tracks), "hinges": int(len(linkage.v)),
            "joints": int(linkage.n_joints),
            "alpha_range": [float(a) for a in linkage.alpha_range]}
