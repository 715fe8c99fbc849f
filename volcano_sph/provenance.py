"""Provenance of validation reports: which code made them, and whether the tree still matches.

Every ``reports/<case>.nc`` records (``validation/runner.py``):

- ``source_hash``: sha256 over the sorted relative paths and bytes of the files the report depends
  on: every ``volcano_sph/**/*.py`` (``__pycache__`` excluded), the case's own file
  ``validation/<case>.py`` and the extra files the case module names in ``SOURCES = [...]`` (scene
  files ``cases/*.toml``, helper modules such as ``tests/scenes.py``); a scene file that names a
  heightfield (``[[boundary]] file = ...``) brings that file in too;
- ``sources`` (JSON list of those paths) and ``source_file_hashes`` (JSON {path: sha256}), so a
  stale report can say which file changed;
- ``git_rev`` (``<short rev>`` or ``<short rev>-dirty`` when tracked files differ from HEAD),
  ``versions`` (JSON), ``quick`` (0/1) and ``wall_time_s`` (the case's wall time).

``stale()`` compares the recorded hash of every report with the hash of the tree as it is now.
``SOURCES`` is read from the case file as a literal (``ast``), without importing the case.
"""
from __future__ import annotations

import ast
import hashlib
import json
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "volcano_sph"


def package_files(root=ROOT) -> list[str]:
    """Relative paths (posix) of every volcano_sph/**/*.py, __pycache__ excluded, sorted."""
    root = Path(root)
    return sorted(p.relative_to(root).as_posix() for p in (root / PACKAGE).rglob("*.py")
                  if "__pycache__" not in p.parts)


def case_file(name, root=ROOT) -> Path:
    return Path(root) / "validation" / f"{name}.py"


def declared_sources(name, root=ROOT) -> list[str]:
    """The case module's ``SOURCES`` list (a literal at module level), [] when it has none."""
    tree = ast.parse(case_file(name, root).read_text())
    for node in tree.body:
        targets = (node.targets if isinstance(node, ast.Assign)
                   else [node.target] if isinstance(node, ast.AnnAssign) and node.value is not None else [])
        if any(isinstance(t, ast.Name) and t.id == "SOURCES" for t in targets):
            return [str(s) for s in ast.literal_eval(node.value)]
    return []


def _scene_files(toml_path: Path, root: Path) -> list[str]:
    """Heightfield files a scene reads (``[[boundary]] file = ...``, relative to the scene file)."""
    import tomllib
    try:
        doc = tomllib.loads(toml_path.read_text())
    except Exception:
        return []
    out = []
    for b in doc.get("boundary", []) or []:
        f = b.get("file") if isinstance(b, dict) else None
        if f:
            p = (toml_path.parent / f).resolve()
            try:
                out.append(p.relative_to(root.resolve()).as_posix())
            except ValueError:
                out.append(str(p))
    return out


def case_sources(name, root=ROOT) -> list[str]:
    """Every file the report of case ``name`` depends on (relative posix paths, sorted, unique)."""
    root = Path(root)
    extra = declared_sources(name, root)
    files = set(package_files(root)) | {case_file(name, root).relative_to(root).as_posix()} | set(extra)
    for f in extra:
        if f.endswith(".toml"):
            files |= set(_scene_files(root / f, root))
    return sorted(files)


def file_hashes(paths, root=ROOT) -> dict:
    """{path: sha256 hex of the file's bytes} ('missing' for a file that does not exist)."""
    out = {}
    for rel in paths:
        p = Path(root) / rel
        out[rel] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "missing"
    return out


def source_hash(paths, root=ROOT) -> str:
    """sha256 over the sorted relative paths and bytes of ``paths`` (a missing file counts as the
    word 'missing')."""
    h = hashlib.sha256()
    for rel in sorted(set(paths)):
        p = Path(root) / rel
        data = p.read_bytes() if p.is_file() else b"missing"
        h.update(rel.encode() + b"\0" + str(len(data)).encode() + b"\0" + data + b"\0")
    return h.hexdigest()


def git_rev(root=ROOT) -> str:
    """Short HEAD revision, with '-dirty' when tracked files differ from it; 'unknown' outside git."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=root, timeout=10).stdout.strip()
        if not rev:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, cwd=root, timeout=30).stdout.strip()
        return rev + ("-dirty" if dirty else "")
    except Exception:
        return "unknown"


def provenance(name, quick, wall_time_s, root=ROOT) -> dict:
    """The netCDF attributes the runner adds to the report of case ``name``."""
    from .io import versions
    paths = case_sources(name, root)
    return {"git_rev": git_rev(root), "versions": json.dumps(versions()), "source_hash": source_hash(paths, root),
            "sources": json.dumps(paths), "source_file_hashes": json.dumps(file_hashes(paths, root)),
            "quick": int(bool(quick)), "wall_time_s": float(wall_time_s)}


def report_status(report_path, name=None, root=ROOT) -> dict:
    """{'case', 'report', 'stale' (bool), 'reason', 'changed' (files)} of one reports/<case>.nc."""
    import xarray as xr
    report_path = Path(report_path)
    name = name or report_path.stem
    with xr.open_dataset(report_path) as d:
        attrs = dict(d.attrs)
    st = {"case": name, "report": str(report_path), "stale": False, "reason": "", "changed": [],
          "recorded": attrs.get("source_hash", ""), "git_rev": attrs.get("git_rev", "?")}
    if not case_file(name, root).exists():
        st.update(stale=True, reason="no validation/%s.py makes this report" % name)
        return st
    paths = case_sources(name, root)
    now = source_hash(paths, root)
    st["current"] = now
    if "source_hash" not in attrs:
        st.update(stale=True, reason="no source_hash recorded")
        return st
    if attrs["source_hash"] != now:
        rec = json.loads(attrs.get("source_file_hashes", "{}") or "{}")
        cur = file_hashes(paths, root)
        changed = sorted(p for p in set(rec) | set(cur) if rec.get(p) != cur.get(p))
        st.update(stale=True, reason="source hash differs", changed=changed)
    return st


def stale(reports="reports", cases=None, root=ROOT) -> list[dict]:
    """Status of every reports/*.nc (and of every case in ``cases`` without a report: 'missing');
    only the stale ones are returned."""
    reports = Path(reports)
    out = []
    seen = set()
    for f in sorted(reports.glob("*.nc")):
        seen.add(f.stem)
        st = report_status(f, root=root)
        if st["stale"]:
            out.append(st)
    for name in cases or []:
        if name not in seen:
            out.append({"case": name, "report": str(reports / f"{name}.nc"), "stale": True,
                        "reason": "missing", "changed": []})
    return out


#: rendered paper figures (``volcano-sph compare``, ``make figures``) shipped under reports/
FIGURES = ("fig6_slope.png", "fig7_casa.png")


def figure_status(png_path, root=ROOT) -> dict:
    """{'figure', 'stale', 'reason', 'changed'} of a rendered figure from its ``<png>.json`` record:
    stale when the source hash of the files it names (volcano_sph/, scene files, the Makefile
    recipe) differs from the tree, when volcano_sph/ has files it does not name, when a run it shows
    was simulated by another volcano_sph/ than the one that drew it (the runs record their source
    hash), or when the PNG's bytes are not those recorded."""
    png_path = Path(png_path)
    rec_path = Path(str(png_path) + ".json")
    st = {"case": png_path.name, "report": str(png_path), "stale": False, "reason": "", "changed": [],
          "git_rev": "?"}
    if not png_path.exists() or not rec_path.exists():
        st.update(stale=True, reason="missing (make figures)")
        return st
    rec = json.loads(rec_path.read_text())
    st["git_rev"] = rec.get("git_rev", "?")
    paths = rec.get("sources", [])
    gone = sorted(p for p in paths if not (Path(root) / p).is_file())
    if gone:
        st.update(stale=True, reason="files it was made from are gone", changed=gone)
    elif source_hash(paths, root) != rec.get("source_hash"):
        cur = file_hashes(paths, root)
        rec_h = rec.get("source_file_hashes", {})
        changed = sorted(p for p in set(rec_h) | set(cur) if rec_h.get(p) != cur.get(p))
        st.update(stale=True, reason="source hash differs", changed=changed)
    elif set(package_files(root)) - set(paths):
        st.update(stale=True, reason="volcano_sph/ has files the figure does not record",
                  changed=sorted(set(package_files(root)) - set(paths)))
    else:
        import hashlib
        runs = {r.get("run"): r.get("source_hash", "") for r in rec.get("runs", [])}
        old = sorted(k for k, h in runs.items() if h != rec.get("package_hash"))
        if old:  # simulations of other code than the code that drew them
            st.update(stale=True, reason=f"run(s) {', '.join(old)} were simulated by another volcano_sph/ than the "
                                         f"figure was drawn with")
        elif rec.get("png_sha256") != hashlib.sha256(png_path.read_bytes()).hexdigest():
            st.update(stale=True, reason="the PNG is not the one its record describes")
    return st


def stale_figures(reports="reports", root=ROOT) -> list[dict]:
    """The stale (or missing) ones of FIGURES."""
    out = []
    for name in FIGURES:
        st = figure_status(Path(reports) / name, root)
        if st["stale"]:
            out.append(st)
    return out
