"""Rigid motion of the bars as the linkage folds (paper 3: rotation in the unit plane).

A bar turns about its unit's plane normal and translates with its hinge, so
its motion between two alphas is one rigid transform; the bend
(:mod:`linkcad.deform`), the thick-part CCD and the kit's poses all use it.
"""

import numpy as np


def bar_motion(linkage, a0, a1):
    """(B, 4, 4) rigid motions taking each bar from its pose at a0 to a1.

    Rotation about the unit's plane normal (the angle between the arm to
    end 0 at a0 and at a1) plus the hinge's translation.
    """
    bp0, bp1 = linkage.bar_points(a0), linkage.bar_points(a1)
    n = linkage.plane_normal[linkage.bar_unit]
    u0, u1 = bp0[:, 0] - bp0[:, 1], bp1[:, 0] - bp1[:, 1]
    ang = np.arctan2(np.einsum("ij,ij->i", np.cross(u0, u1), n), np.einsum("ij,ij->i", u0, u1))
    K = np.zeros((len(n), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -n[:, 2], n[:, 1], -n[:, 0]
    K = K - K.transpose(0, 2, 1)
    R = np.eye(3) + np.sin(ang)[:, None, None] * K + (1 - np.cos(ang))[:, None, None] * K @ K
    M = np.tile(np.eye(4), (len(n), 1, 1))
    M[:, :3, :3] = R
    M[:, :3, 3] = bp1[:, 1] - np.einsum("nij,nj->ni", R, bp0[:, 1])
    return M
