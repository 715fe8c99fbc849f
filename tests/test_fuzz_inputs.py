"""Property-based input fuzzing (issue 14): scene files made by mutating shipped scenes (values of
every type, NaN/inf, extremes, unknown keys, missing sections, geometry shifts, bad bytes) either
load, plan and run a step, or end with one line ``error: ...`` and exit 2; never a traceback.
A fixed seed (derandomize) and a bounded example count keep it under two minutes."""
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from tests.scenes import TINY_DAM, VENT
from volcano_sph.cli import main

CASES = Path(__file__).resolve().parents[1] / "cases"
BASES = [tomllib.loads(TINY_DAM), tomllib.loads(TINY_DAM + VENT)] + \
    [tomllib.loads((CASES / f"{c}.toml").read_text()) for c in ("eruption", "slope", "stress_remelt")]


def _dumps(d):
    """A small TOML writer for scene dicts (tables, arrays of tables, scalars, arrays)."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
        if isinstance(v, int):
            return str(v)
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f'"{k}" = {val(x)}' for k, x in v.items()) + "}"
        raise TypeError(v)

    out = []

    def table(prefix, t):
        scal = {k: v for k, v in t.items() if not isinstance(v, dict) and not
                (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))}
        out.extend(f'"{k}" = {val(v)}' for k, v in scal.items())
        for k, v in t.items():
            name = f"{prefix}.{k}" if prefix else k
            if isinstance(v, dict):
                out.append(f"[{name}]")
                table(name, v)
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for x in v:
                    out.append(f"[[{name}]]")
                    table(name, x)
    table("", d)
    return "\n".join(out) + "\n"


def _paths(d, prefix=()):
    for k, v in d.items():
        p = prefix + (k,)
        yield p
        if isinstance(v, dict):
            yield from _paths(v, p)
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for i, x in enumerate(v):
                yield from _paths(x, p + (i,))


VALUES = st.one_of(
    st.sampled_from([0, -1, 1, 2, 10**9, 0.0, -0.0, 1e-300, 1e300, -1e300, math.nan, math.inf, -math.inf,
                     True, False, "", "x", "cubic_spline", [], [0.0], [1.0, 2.0], [0.0, 0.0, 0.0],
                     [-1e6, 0.0, 1e6], [math.nan, 0.0, 0.0], [True, False, True], {}, {"a": 1}, [[1.0]]]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-10**12, max_value=10**12),
    st.text(max_size=8),
    st.lists(st.floats(min_value=-10, max_value=10), min_size=0, max_size=4),
)


@st.composite
def mutated_scene(draw):
    base = draw(st.sampled_from(range(len(BASES))))
    d = tomllib.loads(_dumps(BASES[base]))  # a deep copy
    paths = list(_paths(d))
    extra = [("solver", "dt_fixed"), ("solver", "particle_spacing"), ("domain", "periodic"),
             ("effects", "conduction", "form"), ("effects", "viscosity", "model"), ("boundary", 0, "height"),
             ("fluid", 0, "lower"), ("emitter", 0, "rate"), ("nonsense",), ("solver", "nonsense")]
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["set", "set", "set", "delete", "shift"]))
        path = draw(st.sampled_from(paths + extra))
        parent = d
        try:
            for k in path[:-1]:
                parent = parent[k]
        except (KeyError, IndexError, TypeError):
            continue
        key = path[-1]
        if not isinstance(parent, (dict, list)) or (isinstance(parent, list) and not isinstance(key, int)):
            continue
        if isinstance(parent, list) and key >= len(parent):
            continue
        if op == "delete":
            if isinstance(parent, dict):
                parent.pop(key, None)
            continue
        if op == "shift" and isinstance(parent, dict) and isinstance(parent.get(key), list) \
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in parent[key]):
            dx = draw(st.sampled_from([-0.5, -0.06, 0.06, 0.5, 5.0]))
            parent[key] = [x + dx for x in parent[key]]  # geometry overlaps and blocks leaving the box
            continue
        parent[key] = draw(VALUES)
    return d


def _one_line_or_ok(capsys, args):
    rc = main(args)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc in (0, 2), (rc, err)
    if rc == 2:
        assert len(err) == 1 and err[0].startswith("error: "), err
    return rc


@settings(max_examples=300, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(mutated_scene())
def test_mutated_scenes_load_or_fail_in_one_line(tmp_path_factory, capsys, d):
    from volcano_sph.checks import estimate
    from volcano_sph.scene import SceneError, load
    tmp = tmp_path_factory.mktemp("fuzz")
    f = tmp / "scene.toml"
    try:
        f.write_text(_dumps(d))
    except (TypeError, ValueError):
        return
    if _one_line_or_ok(capsys, ["plan", str(f)]) != 0:
        event("refused by plan (one line, exit 2)")
        return
    try:
        sc_ = load(f)
    except SceneError:
        pytest.fail("plan accepted a scene that load refuses")
    e = estimate(sc_)
    if e["fluid"] + e["vents"] + e["boundary"] < 30_000:  # small enough to take a step here
        rc = _one_line_or_ok(capsys, ["run", str(f), "--out", str(tmp / "out"), "--no-progress", "--max-steps", "1"])
        event("planned, then ran a step" if rc == 0 else "planned, refused by run (one line, exit 2)")
    else:
        event("planned (too large to run here)")


@settings(max_examples=30, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=200), st.sampled_from(["--set", None]), st.text(max_size=12))
def test_arbitrary_bytes_and_overrides_fail_in_one_line(tmp_path_factory, capsys, raw, flag, over):
    tmp = tmp_path_factory.mktemp("fuzzb")
    f = tmp / "scene.toml"
    f.write_bytes(raw)
    args = ["plan", str(f)] + ([flag, over] if flag else [])
    _one_line_or_ok(capsys, args)
