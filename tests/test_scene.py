"""Bad input gets one clear SceneError naming the key path; the CLI prints one line, exits 2."""
import subprocess
import sys

import pytest

from tests.scenes import TINY_DAM, tiny_dam
from volcano_sph import scene as sc

BAD = [
    ({"solver.viscosty": 1.0}, "solver.viscosty: unknown key; valid keys here:"),
    ({"effects.viscosty": {"model": "morris1997"}}, "effects.viscosty: unknown key"),
    ({"solver.max_density_error": -0.01}, "solver.max_density_error: must be >"),
    ({"solver.max_density_error": 0.0}, "solver.max_density_error: must be >"),
    ({"solver.particle_spacing": 0.0}, "solver.particle_spacing: must be >"),
    ({"solver.particle_spacing": "fine"}, "solver.particle_spacing: must be a float"),
    ({"material.rest_density": -1.0}, "material.rest_density: must be >"),
    ({"material.rest_density": float("nan")}, "material.rest_density: must be finite"),
    ({"solver.end_time": float("inf")}, "solver.end_time: must be finite"),
    ({"solver.pressure": "wcsph"}, "solver.pressure: unknown value 'wcsph'; allowed: pcisph"),
    ({"solver.min_iterations": 2.5}, "solver.min_iterations: must be an integer"),
    ({"solver.min_iterations": 50, "solver.max_iterations": 10}, "solver.min_iterations: must be <="),
    ({"domain.gravity": [0, 0]}, "domain.gravity: must be a list of 3 numbers"),
    ({"solver.warm_start": 1}, "solver.warm_start: must be true or false"),
    ({"effects.viscosity": {"model": "magic"}}, "effects.viscosity.model: unknown value 'magic'"),
    # a key of another model is rejected, not silently ignored (the effect owns its parameters)
    ({"effects.viscosity": {"model": "morris1997", "wall": "no_slip", "q": 5.0}},
     "effects.viscosity.q: not a key of model 'morris1997' (it belongs to seeton2006); valid keys with this model:"
     " model, wall"),
    ({"effects.viscosity": {"wall": "no_slip", "integration": "implicit"}},
     "effects.viscosity.integration: not a key of model 'morris1997'"),
    ({"effects.viscosity": {"model": ["seeton2006"], "wall": "no_slip"}}, "effects.viscosity.model: unknown value"),
    ({"effects.conduction": 3}, "effects.conduction: must be a table"),
    ({"effects.phase": {"T_solidify": 1e5}}, "effects.phase.T_solidify: must be <= 10000.0"),
    ({"fluid": [{"lower": [0, 0, 0], "upper": [5, 0.2, 0.3]}]}, "fluid[0]: block"),
    ({"boundary": [{"type": "box", "lower": [0, 0, 0], "upper": [0.6, 0.2, 0.45]}]}, "boundary[0]: the box walls"),
    ({"boundary": [{"type": "box", "lyers": 2}]}, "boundary[0].lyers: unknown key"),
    ({"boundary": [{"type": "box", "layers": 1}]}, "boundary[0].layers: must be >= 2"),
]


@pytest.mark.parametrize("override,message", BAD)
def test_bad_values_raise_scene_error_naming_the_key(override, message):
    with pytest.raises(sc.SceneError) as e:
        tiny_dam(**override)
    assert message in str(e.value), str(e.value)


def test_good_scene_loads_with_units():
    s = tiny_dam()
    assert s.h == pytest.approx(0.1)
    assert s.effects.viscosity.model == "morris1997"
    rows = sc.describe()
    assert any("`solver.max_density_error`" in r for r in rows)


def test_cli_prints_one_line_and_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY_DAM.replace("max_density_error = 0.01", "max_density_error = -1"))
    r = subprocess.run([sys.executable, "-m", "volcano_sph.cli", "run", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: solver.max_density_error"), r.stderr
    assert "Traceback" not in r.stderr


def test_shipped_cases_load():
    from pathlib import Path
    cases = sorted(Path(__file__).resolve().parents[1].glob("cases/*.toml"))
    assert len(cases) >= 4
    for c in cases:
        sc.load(c)


def test_every_effect_section_is_declared_by_its_physics_module():
    # the registry is discovered: each [effects.<key>] is built from the Params of a physics module's class
    from volcano_sph.effects import SECTIONS
    assert {"collision", "friction", "conduction", "cooling", "phase", "smoke", "viscosity", "xsph"} <= set(SECTIONS)
    assert set(SECTIONS["viscosity"]) == {"morris1997", "seeton2006"}
    for key, models in SECTIONS.items():
        for m, cls in models.items():
            assert cls.__module__.startswith("volcano_sph.physics."), (key, m)
            assert cls.Params.__module__ == cls.__module__, (key, m)
    s = tiny_dam(**{"effects.viscosity": {"model": "seeton2006", "preset": "water", "wall": "no_slip"},
                    "effects.conduction": {}, "fluid[0].temperature": 300.0})
    assert type(s.effects.viscosity).__name__ == "Seeton2006Params" and s.effects.viscosity.preset == "water"


def test_an_effect_does_its_work_in_the_method_named_after_its_slot(monkeypatch):
    # every effect class implements the hook of its Algorithm 2 slot; a class that names a slot
    # without that method (here: one with the old generic apply) is refused when the registry loads
    from volcano_sph import effects as ef
    for models in ef.SECTIONS.values():
        for cls in models.values():
            if not getattr(cls, "part_of", None):
                assert callable(getattr(cls, ef.SLOTS[ef.slot_of(cls)])), cls

    class Wrong:
        key, stage, Params = "wrong", "viscosity", object

        def apply(self, ctx):
            pass
    import types
    mod = types.ModuleType("volcano_sph.physics.zz_wrong")
    mod.EFFECTS = (Wrong,)
    import pkgutil
    real = pkgutil.iter_modules
    monkeypatch.setattr(pkgutil, "iter_modules", lambda path: list(real(path)) + [types.SimpleNamespace(name="zz_wrong")])
    import importlib
    real_imp = importlib.import_module
    monkeypatch.setattr(importlib, "import_module", lambda n: mod if n.endswith("zz_wrong") else real_imp(n))
    with pytest.raises(ValueError, match="obtain_viscosity"):
        ef._discover()
