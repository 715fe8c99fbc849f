"""Registers, spills and shared memory of every CUDA kernel of the solver, from ptxas, without a GPU.

Every kernel the solver launches on tests/scenes.py coverage_scenes() (recorded by the dry CUDA
backend of volcano_sph/backends/ptx.py, with the argument types of its real launches) is compiled to
PTX for the target (sm_90 = H100 by default) and assembled by NVIDIA's ptxas with ``-v``, which
reports per kernel the registers per thread, spill stores and loads [bytes], stack frame [bytes] and
shared memory [bytes]. A kernel that spills moves registers through local memory on every access:
the report lists them and exits 1 when any spills (the issue-15 criterion: no kernel spilling).
Occupancy follows from the registers: an SM has 65,536 registers; blocks of T threads (the solver's
THREADS, volcano_sph/backends/cuda.py) at R registers per thread fit floor(65536 / (T R)) blocks per
SM (at most 2048 / T resident threads' worth on sm_90). Compiled for the cubic spline kernel (the
one every coverage scene uses); the compile loop follows volcano_sph/backends/ptx.py compile_all.

ptxas: $PTXAS, or the one of the ``nvidia-cuda-nvcc`` wheel (the ``ptxas`` extra: pip install
'volcano-sph[ptxas]'; no GPU or CUDA driver needed), or ``ptxas`` on PATH.
Usage: python -m benchmarks.ptxas_report [--cc 9.0] [--out benchmarks/results/ptxas_sm90.json]
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def find_ptxas():
    """Path of ptxas, or None: $PTXAS, else the nvidia-cuda-nvcc wheel's (the same CUDA release as the
    environment's NVVM, so it accepts the PTX version numba emits), else the one on PATH (a system
    CUDA may be older: 13.0's ptxas rejects the PTX ISA 9.5 of NVVM 13.5)."""
    if os.environ.get("PTXAS"):
        return os.environ["PTXAS"]
    for base in {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}:
        hits = sorted(glob.glob(os.path.join(base, "nvidia", "*", "bin", "ptxas"))
                      + glob.glob(os.path.join(base, "nvidia", "cuda_nvcc", "bin", "ptxas")))
        if hits:
            return hits[-1]
    return shutil.which("ptxas")


_FN = re.compile(r"Compiling entry function '([^']+)' for '(sm_\d+)'")
_PROPS = re.compile(r"Function properties for (\S+)")
_USED = re.compile(r"Used (\d+) registers")
_SPILL = re.compile(r"(\d+) bytes stack frame, (\d+) bytes spill stores, (\d+) bytes spill loads")
_SMEM = re.compile(r"(\d+) bytes smem")


def parse_ptxas(text):
    """ptxas -v output -> list of dicts (entry, registers, stack, spill_stores, spill_loads, smem)."""
    out, cur, props = [], None, None
    for line in text.splitlines():
        m = _FN.search(line)
        if m:
            cur = {"entry": m.group(1), "registers": None, "stack": 0, "spill_stores": 0, "spill_loads": 0,
                   "smem": 0}
            out.append(cur)
            props = None
            continue
        if cur is None:
            continue
        m = _PROPS.search(line)
        if m:  # the properties that follow are this function's (the entry's, or a callee's: not counted)
            props = m.group(1)
            continue
        m = _SPILL.search(line)
        if m and props == cur["entry"]:
            cur["stack"], cur["spill_stores"], cur["spill_loads"] = map(int, m.groups())
        m = _USED.search(line)
        if m:
            cur["registers"] = int(m.group(1))
            s = _SMEM.search(line)
            cur["smem"] = int(s.group(1)) if s else 0
    return out


def kernel_ptx(cc):
    """{kernel name: [ptx text per recorded signature]} for every kernel the coverage scenes launch."""
    import numpy as np
    import numba.cuda.dispatcher as disp
    from numba import cuda

    from tests.scenes import coverage_scenes
    from volcano_sph.backends import ptx as P
    b = P.dry_backend("cubic_spline")
    with np.errstate(all="ignore"):  # dry arrays are zeros (as in compile_all)
        P.exercise(b, coverage_scenes(), 2)
    from volcano_sph.backends import cuda as cb
    from volcano_sph.stages import table
    missing = sorted((set(P._all_kernels(cb)) | set(table())) - set(b.records))
    if missing:
        raise RuntimeError(f"kernels no coverage scene launched (not reported): {missing}")
    saved = disp.get_current_device
    disp.get_current_device = lambda: P._FakeDevice(cc)
    try:
        return {name: [cuda.compile_ptx(kern.py_func, sig, cc=cc)[0] for sig in sorted(sigs, key=str)]
                for name, (kern, sigs) in sorted(b.records.items())}
    finally:
        disp.get_current_device = saved


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cc", default="9.0", help="compute capability (9.0: H100)")
    p.add_argument("--out", default=None, help="JSON report (default benchmarks/results/ptxas_sm<cc>.json)")
    a = p.parse_args(argv)
    try:
        cc = tuple(int(x) for x in a.cc.split("."))
        assert len(cc) == 2
    except (ValueError, AssertionError):
        print(f"error: --cc {a.cc!r}: give MAJOR.MINOR, e.g. 9.0", file=sys.stderr)
        return 2
    ptxas = find_ptxas()
    if not ptxas:
        print("error: ptxas not found: pip install 'volcano-sph[ptxas]' (nvidia-cuda-nvcc) or set PTXAS",
              file=sys.stderr)
        return 2
    sys.path.insert(0, str(ROOT))
    arch = f"sm_{cc[0]}{cc[1]}"
    from volcano_sph.backends.cuda import THREADS as threads
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for name, ptxs in kernel_ptx(cc).items():
            for k, text in enumerate(ptxs):
                f = Path(d) / f"{name}_{k}.ptx"
                f.write_text(text)
                r = subprocess.run([ptxas, "-v", f"-arch={arch}", "-o", os.devnull, str(f)], capture_output=True,
                                   text=True)
                if r.returncode != 0:
                    print(f"error: ptxas failed on {name}: " + " | ".join(r.stderr.strip().splitlines()[:3]), file=sys.stderr)
                    return 1
                for e in parse_ptxas(r.stdout + r.stderr):
                    regs = e["registers"] or 0
                    e.update(kernel=name, signature=k, threads_per_block=threads,
                             blocks_per_sm=min(2048 // threads, 65536 // max(1, threads * regs)))
                    rows.append(e)
    rows.sort(key=lambda e: (-e["spill_stores"] - e["spill_loads"], -(e["registers"] or 0)))
    spilling = [e for e in rows if e["spill_stores"] or e["spill_loads"]]
    ver = subprocess.run([ptxas, "--version"], capture_output=True, text=True).stdout.strip().splitlines()[-1:]
    print(f"{len(rows)} kernel entries ({len({e['kernel'] for e in rows})} kernels) for {arch}, ptxas "
          f"{' '.join(ver)}")
    print(f"{'kernel':40s} {'regs':>5s} {'spill st/ld [B]':>16s} {'stack [B]':>9s} {'smem [B]':>8s} "
          f"blocks/SM at {threads} threads")
    for e in rows:
        print(f"{e['kernel'][:40]:40s} {e['registers'] or 0:5d} {e['spill_stores']:7d}/{e['spill_loads']:<8d} "
              f"{e['stack']:9d} {e['smem']:8d} {e['blocks_per_sm']:3d}")
    regs = [e["registers"] or 0 for e in rows]
    print(f"registers per thread: max {max(regs)}, median {sorted(regs)[len(regs) // 2]}; "
          f"{len(spilling)} entr{'y' if len(spilling) == 1 else 'ies'} spill")
    out = Path(a.out or ROOT / "benchmarks" / "results" / f"ptxas_{arch}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    from volcano_sph import provenance as pv
    out.write_text(json.dumps({"arch": arch, "ptxas": " ".join(ver), "git_rev": pv.git_rev(),
                               "source_hash": pv.source_hash(pv.package_files()), "kernels": rows}, indent=1) + "\n")
    print(f"wrote {out}")
    return 1 if spilling else 0


if __name__ == "__main__":
    raise SystemExit(main())
