"""Initial particle sampling: fluid blocks on a cubic lattice, boundary walls in >= 2 layers."""
import numpy as np


def lattice_block(lower, upper, r0):
    """Cell-centred cubic lattice of spacing r0 [m] filling the box lower..upper [m]."""
    lo = np.asarray(lower, float)
    hi = np.asarray(upper, float)
    n = np.maximum(1, np.round((hi - lo) / r0).astype(int))
    axes = [lo[k] + (np.arange(n[k]) + 0.5) * r0 for k in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)


def box_walls(lower, upper, r0, layers, open_top=True):
    """Boundary particles around the inner box lower..upper [m]: ``layers`` layers outside each face
    (edges and corners filled), with unit normals pointing into the box. Returns (x, n)."""
    lo = np.asarray(lower, float)
    hi = np.asarray(upper, float)
    pad = layers * r0
    outer_hi = hi + pad
    if open_top:
        outer_hi[2] = hi[2]
    pts = lattice_block(lo - pad, outer_hi, r0)
    inside = np.all((pts > lo) & (pts < hi), axis=1)
    pts = pts[~inside]
    n = np.zeros_like(pts)
    n[pts < lo] = 1.0
    n[pts > hi] = -1.0
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return pts, n


def plane(point, normal, size, r0, layers):
    """A rectangular patch of ``layers`` particle layers below a plane through ``point`` [m] with
    outward ``normal``; ``size`` [m] along two tangents. Returns (x, n)."""
    nrm = np.asarray(normal, float)
    nrm /= np.linalg.norm(nrm)
    a = np.array([1.0, 0.0, 0.0]) if abs(nrm[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(nrm, a)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(nrm, t1)
    n1 = max(1, int(round(size[0] / r0)))
    n2 = max(1, int(round(size[1] / r0)))
    u = (np.arange(n1) + 0.5) * r0 - 0.5 * size[0]
    w = (np.arange(n2) + 0.5) * r0 - 0.5 * size[1]
    d = -(np.arange(layers) + 0.5) * r0
    U, Wg, D = np.meshgrid(u, w, d, indexing="ij")
    pts = (np.asarray(point, float)[None, :] + U.ravel()[:, None] * t1 + Wg.ravel()[:, None] * t2
           + D.ravel()[:, None] * nrm)
    return pts, np.repeat(nrm[None, :], len(pts), axis=0)
