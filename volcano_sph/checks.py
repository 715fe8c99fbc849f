"""Checks a scene must pass before anything is allocated or run (``plan`` runs the same ones).

- ``estimate(scene)``: particle counts and memory [bytes] from the geometry alone (no sampling),
  so that an absurd size (``particle_spacing = 1e-5``, a vent rate of 1e6 m^3/s, a domain of 1e300 m)
  is refused with the number and the key to change instead of dying in an allocation.
- ``check_geometry(scene, state, src)``: fluid particles inside walls, rock or a plane's layers, and
  vents below the ground or inside walls, on the sampled initial state.
All raise SceneError (one line: key path, what is wrong, what to change; exit 2 at the command line).
"""
from __future__ import annotations

import math
import os

import numpy as np

#: bytes per particle of the solver's arrays (layout: persistent fields, their reorder buffers,
#: scratch fields, 40 fluid-fluid + 10 fluid-boundary neighbour slots of int64 and their kernel
#: factors of float64 (neighbors.pair_kernel_i), the CPU search's rows of 48 int32 grown 1.5x, plus
#: the effects' fields, rounded up): fluid, boundary (positions, normals, volumes, lists, wall
#: constraint); their cell tables (volcano_sph/neighbors.py) come on top, from ``table_bytes``:
#: 2-6 rows of 3 int64 per point hashed, one row per grid cell when direct-mapped (a small grid).
BYTES_FLUID = 1900
BYTES_BOUNDARY = 800
#: refuse a scene whose estimate exceeds this fraction of the machine's physical memory
MEMORY_FRACTION = 0.8


def physical_memory():
    """Physical memory of this machine [bytes] (None where unknown)."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return None


def _count(extent, r0):
    return math.prod(max(1.0, e / r0 + 1.0) for e in extent)


def estimate(scene):
    """Counts and bytes from the geometry (upper bounds within a few per cent of the sampled counts):
    {"fluid", "boundary", "vents", "grid_cells", "bytes"}."""
    s, d = scene.solver, scene.domain
    r0 = s.particle_spacing
    fluid = sum(_count([b.upper[k] - b.lower[k] for k in range(3)], r0) for b in scene.fluid)
    bnd = 0.0
    for b in scene.boundary:
        if b.type == "box":
            pad = b.layers * r0
            outer = [b.upper[k] - b.lower[k] + 2 * pad for k in range(3)]
            inner = [b.upper[k] - b.lower[k] for k in range(3)]
            bnd += _count(outer, r0) - _count(inner, r0) * 0.9
        elif b.type == "terrain":
            size = b.size if not b.file else [d.upper[0] - d.lower[0], d.upper[1] - d.lower[1]]
            bnd += _count(size, r0) * (b.layers + 2)
        else:
            bnd += _count(b.size, r0) * b.layers
    vents = 0.0
    for e in scene.emitter:
        R = math.sqrt(e.rate / (math.pi * e.speed)) if e.rate > 0 else e.radius
        disc = math.pi * (R / r0 + 1.0) ** 2
        n_erupt = e.count if e.count > 0 else max(0.0, math.ceil((s.end_time - e.start) / e.period))
        vents += disc * (e.speed * e.duration / r0 + 1.0) * n_erupt
    cells = math.prod(max(1.0, (d.upper[k] - d.lower[k]) / scene.h) for k in range(3))
    from .neighbors import table_bytes
    cap = min(cells, 2.0 ** 62)  # table_bytes takes an int; a grid this large is refused below anyway
    tables = (table_bytes(min(fluid + vents, 2 ** 50), cap, 1.5) + table_bytes(min(bnd, 2 ** 50), cap)
              if math.isfinite(fluid + vents + bnd + cells) else float("inf"))
    total = (fluid + vents) * BYTES_FLUID + bnd * BYTES_BOUNDARY + tables
    return {"fluid": fluid, "boundary": bnd, "vents": vents, "grid_cells": cells, "bytes": total}


def check_size(scene):
    """Refuse a scene whose arrays would not fit in this machine's memory (before any allocation)."""
    from .scene import SceneError
    e = estimate(scene)
    mem = physical_memory()
    if not all(math.isfinite(v) for v in e.values()):
        raise SceneError("solver.particle_spacing: the scene's particle count overflows (check the domain, "
                         "block, boundary and emitter sizes against solver.particle_spacing)")
    from .solver import MAX_GRID_CELLS
    if e["grid_cells"] > MAX_GRID_CELLS:
        raise SceneError(f"domain: about {e['grid_cells']:.3g} grid cells of h = {scene.h} m exceed {MAX_GRID_CELLS:.3g}; "
                         "shrink the domain or enlarge solver.particle_spacing")
    if mem is not None and e["bytes"] > MEMORY_FRACTION * mem:
        sp = f"raise solver.particle_spacing (now {scene.solver.particle_spacing} m)"
        parts = {f"the fluid blocks: {sp} or shrink them": e["fluid"] * BYTES_FLUID,
                 f"the boundaries: {sp} or shrink them": e["boundary"] * BYTES_BOUNDARY,
                 f"the vents: lower emitter rate, duration or count, or {sp}": e["vents"] * BYTES_FLUID}
        key = max(parts, key=parts.get)
        raise SceneError(f"scene size: about {e['bytes'] / 1e9:.3g} GB ({e['fluid'] + e['vents']:.3g} lava, "
                         f"{e['boundary']:.3g} boundary particles, {e['grid_cells']:.3g} grid cells) exceeds "
                         f"{MEMORY_FRACTION:.0%} of this machine's {mem / 1e9:.3g} GB; most of it is {key}")
    return e


def check_geometry(scene, fluid_x, fluid_block, boundary_x):
    """Fluid inside walls, rock or plane layers; vents below the ground or inside walls."""
    from .scene import SceneError
    r0 = scene.solver.particle_spacing
    tol = 1e-9 * r0
    for j, b in enumerate(scene.boundary):
        if b.type == "box":
            lo, hi = np.asarray(b.lower, float), np.asarray(b.upper, float)
            pad = b.layers * r0
            olo, ohi = lo - pad, hi + pad

            def in_walls(x):
                inner = np.all((x > lo - tol) & (x < hi + tol), axis=1)
                if b.open_top:
                    inner |= np.all((x[:, :2] > lo[:2] - tol) & (x[:, :2] < hi[:2] + tol), axis=1) & (x[:, 2] >= hi[2])
                outer = np.all((x > olo) & (x < ohi), axis=1)
                return outer & ~inner
            where = f"the walls of boundary[{j}] (a box, inner {list(b.lower)}..{list(b.upper)} m)"
        elif b.type == "terrain":
            from .terrain import depth_below, terrain_of
            H, cell, origin = terrain_of(b, scene)

            def in_walls(x, H=H, cell=cell, origin=origin):
                return depth_below(H, cell, origin, x, 2 * r0) > 0.5 * r0
            where = f"the rock of boundary[{j}] (terrain; more than r0/2 below its surface)"
        else:
            p0 = np.asarray(b.point, float)
            nn = np.asarray(b.normal, float) / np.linalg.norm(b.normal)

            def in_walls(x, p0=p0, nn=nn, b=b):
                dist = (x - p0) @ nn  # below the plane: negative
                return (dist < -0.5 * r0) & (dist > -(b.layers + 0.5) * r0)
            where = f"the layers of boundary[{j}] (a plane)"
        if len(fluid_x):
            bad = in_walls(fluid_x)
            if bad.any():
                i = int(fluid_block[np.argmax(bad)])
                fb = scene.fluid[i]
                raise SceneError(f"fluid[{i}]: {int(bad.sum())} of its particles lie inside {where}; move or shrink "
                                 f"the block (lower {list(fb.lower)}, upper {list(fb.upper)} m)")
        for i, e in enumerate(scene.emitter):
            if in_walls(np.asarray([e.position], float))[0]:
                raise SceneError(f"emitter[{i}].position: {list(e.position)} m lies inside {where}; put the vent "
                                 f"at or above the surface")
    # any other overlap (a second boundary through the fluid, planes of any orientation): fluid
    # particles closer than r0/2 to a boundary particle
    if len(fluid_x) and len(boundary_x):
        from scipy.spatial import cKDTree
        dist, _ = cKDTree(boundary_x).query(fluid_x, k=1, distance_upper_bound=0.5 * r0)
        bad = dist < 0.5 * r0
        if bad.any():
            i = int(fluid_block[np.argmax(bad)])
            raise SceneError(f"fluid[{i}]: {int(bad.sum())} of its particles lie closer than r0/2 = {0.5 * r0} m to "
                             f"boundary particles (inside a wall); move or shrink the block")
