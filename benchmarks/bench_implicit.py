"""Cost of the implicit viscosity solve on the viscosity-contrast hard case: wall time per step and
the share of each stage, with the mean CG iterations per step.

JIT warm-up and the first 40 steps run outside the timer (the contrast builds up as the lava cools);
then 60 steps are timed. Usage: python -m benchmarks.bench_implicit [--steps 60] [--backend cpu]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from volcano_sph import scene as sc
from volcano_sph.solver import Solver

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--warm", type=int, default=40)
    p.add_argument("--backend", default="cpu")
    a = p.parse_args(argv)
    s = Solver(sc.load(ROOT / "cases/stress_viscosity_contrast.toml"), a.backend)
    for _ in range(a.warm):
        s.step()
    for k in s.timers:
        s.timers[k] = 0.0
    its = []
    t0 = time.perf_counter()
    for _ in range(a.steps):
        its.append(s.step().get("cg_iterations", 0))
    wall = time.perf_counter() - t0
    print(f"stress_viscosity_contrast: {s.n_fluid} fluid particles, {a.steps} steps in {wall:.3f} s "
          f"({wall / a.steps * 1e3:.2f} ms/step), CG {np.mean(its):.1f} it/step; viscosity stage "
          f"{s.timers['viscosity']:.3f} s; shares: "
          + " ".join(f"{k}={v / wall:.1%}" for k, v in s.timers.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
