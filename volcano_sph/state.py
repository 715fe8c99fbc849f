"""The whole simulation state in one place: particle fields (structure of arrays), time, step, dt,
RNG state. Checkpoints save exactly this, so a resumed run continues bit for bit on the CPU.

Only the fields that the enabled effects need are allocated (Table 1 of Zhang et al. 2017 is the
catalogue); ``FLUID_CORE`` is what every PCISPH scene needs.
"""
from __future__ import annotations

import json

import numpy as np

#: persistent per-fluid-particle fields of the core: name -> (components, dtype, unit, long name)
FLUID_CORE = {
    "x": (3, np.float64, "m", "position"),
    "v": (3, np.float64, "m s-1", "velocity"),
    "p": (1, np.float64, "Pa", "pressure"),
    "m": (1, np.float64, "kg", "mass"),
    "pid": (1, np.int64, "1", "particle id (stable across reordering)"),
}
#: scratch fields recomputed every step (never checkpointed, never reordered)
FLUID_SCRATCH = {
    "rho": (1, np.float64, "kg m-3", "density"),
    "rho_pred": (1, np.float64, "kg m-3", "predicted density"),
    "a_np": (3, np.float64, "m s-2", "non-pressure acceleration"),
    "a_p": (3, np.float64, "m s-2", "pressure acceleration"),
    "x_pred": (3, np.float64, "m", "predicted position"),
    "v_pred": (3, np.float64, "m s-1", "predicted velocity"),
    "dunit": (1, np.float64, "Pa m3 s2 kg-1", "PCISPH factor times dt^2, per particle"),
    "err": (1, np.float64, "1", "compression error"),
    "clamped": (1, np.int32, "1", "clamped into the domain this step"),
    "cell": (1, np.int64, "1", "grid cell index"),
    "perm": (1, np.int64, "1", "sort permutation"),
}


class ParticleState:
    """Host-side container of the simulation state (numpy arrays).

    ``fluid``: persistent fluid fields (core + effect fields); ``boundary``: static boundary
    particles (x [m], n [-], V [m^3], psi [kg]); scalars ``t`` [s], ``step``, ``dt`` [s],
    ``rng`` (numpy Generator).
    """

    def __init__(self, fluid: dict, boundary: dict, t=0.0, step=0, dt=0.0, seed=0, meta=None):
        self.fluid = fluid
        self.boundary = boundary
        self.t = float(t)
        self.step = int(step)
        self.dt = float(dt)
        self.rng = np.random.default_rng(seed)
        self.meta = dict(meta or {})  # small JSON-able solver scalars (e.g. last step hit the cap)
        self.smoke = {}  # smoke particles (x, v, age) when the scene has [effects.smoke]

    @property
    def n_fluid(self) -> int:
        return len(self.fluid["x"])

    @property
    def n_boundary(self) -> int:
        return len(self.boundary["x"])

    def save(self, path):
        """Checkpoint to a .npz file (exact)."""
        arrays = {f"fluid__{k}": v for k, v in self.fluid.items()}
        arrays.update({f"boundary__{k}": v for k, v in self.boundary.items()})
        arrays.update({f"smoke__{k}": v for k, v in self.smoke.items()})
        rng = self.rng.bit_generator.state
        with open(path, "wb") as fh:  # the name as given (np.savez would append .npz to a temporary name)
            np.savez(fh, t=self.t, step=self.step, dt=self.dt, rng_state=np.array(json.dumps(rng)),
                     meta=np.array(json.dumps(self.meta)), **arrays)

    @classmethod
    def load(cls, path) -> "ParticleState":
        """Read a checkpoint; anything that is not one (missing, a directory, another file, a truncated
        or foreign .npz) raises SceneError naming ``--resume`` and what is wrong."""
        import zipfile

        from .scene import SceneError
        try:
            return cls._load(path)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, json.JSONDecodeError) as e:
            what = ("no such file" if not __import__("os").path.exists(path) else
                    "a directory" if __import__("os").path.isdir(path) else
                    f"not a volcano-sph checkpoint ({type(e).__name__}: {e})")
            raise SceneError(f"--resume {path}: {what}") from None

    @classmethod
    def _load(cls, path) -> "ParticleState":
        with np.load(path, allow_pickle=False) as z:
            fluid = {k[7:]: z[k].copy() for k in z.files if k.startswith("fluid__")}
            boundary = {k[10:]: z[k].copy() for k in z.files if k.startswith("boundary__")}
            s = cls(fluid, boundary, float(z["t"]), int(z["step"]), float(z["dt"]))
            s.smoke = {k[7:]: z[k].copy() for k in z.files if k.startswith("smoke__")}
            s.rng.bit_generator.state = json.loads(str(z["rng_state"]))
            s.meta = json.loads(str(z["meta"]))
        return s
