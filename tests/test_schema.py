"""`volcano-sph schema`: the JSON Schema of scene files agrees with the loader (scene.py).

Every shipped scene and every scene the validation cases and tests build validates; values the
loader rejects with a one-line error for type, range, unknown key or a key of another model are
rejected by the schema too."""
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

jsonschema = pytest.importorskip("jsonschema")

from tests.scenes import TINY_DAM  # noqa: E402
from volcano_sph import scene as sc  # noqa: E402
from volcano_sph.schema import json_schema  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def validator():
    s = json_schema()
    jsonschema.Draft202012Validator.check_schema(s)
    return jsonschema.Draft202012Validator(s)


def test_cli_prints_the_schema():
    r = subprocess.run([sys.executable, "-m", "volcano_sph.cli", "schema"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["title"] == "volcano-sph scene"


def test_shipped_scenes_validate(validator):
    cases = sorted(ROOT.glob("cases/*.toml"))
    assert len(cases) >= 10
    for c in cases:
        errs = [e.message for e in validator.iter_errors(tomllib.loads(c.read_text()))]
        assert not errs, (c.name, errs[:3])


def _with(over):
    d = tomllib.loads(TINY_DAM)
    for k, v in over.items():
        sc._set_dotted(d, k, v)
    return d


HOT = {"effects.conduction": {"form": "paper"}, "fluid[0].temperature": 300.0}
GOOD = [{}, {"effects.viscosity": {"model": "seeton2006", "preset": "water", "wall": "no_slip",
                                    "integration": "implicit"}, **HOT},
        {"effects.viscosity": {"model": "morris1997", "wall": "no_slip"}},
        {"effects.phase": {"T_solidify": 250.0, "T_melt": 260.0}, **HOT}]

BAD = [{"solver.viscosty": 1.0}, {"effects.viscosty": {}}, {"solver.max_density_error": 0.0},
       {"solver.particle_spacing": "fine"}, {"solver.min_iterations": 2.5}, {"domain.gravity": [0, 0]},
       {"solver.warm_start": 1}, {"effects.viscosity": {"model": "magic", "wall": "no_slip"}},
       {"effects.viscosity": {"model": "morris1997", "wall": "no_slip", "q": 5.0}},
       {"effects.viscosity": {"wall": "no_slip", "integration": "implicit"}},
       {"effects.phase": {"T_solidify": 1e5}}, {"boundary": [{"type": "box", "lyers": 2}]},
       {"effects.viscosity": {"model": "morris1997"}}, {"effects.viscosity": {"model": "seeton2006", "preset": "water"}}]


@pytest.mark.parametrize("over", GOOD)
def test_scenes_the_loader_takes_validate(validator, over):
    sc.loads(TINY_DAM, over)
    assert not [e.message for e in validator.iter_errors(_with(over))]


@pytest.mark.parametrize("over", BAD)
def test_values_the_loader_rejects_are_rejected(validator, over):
    with pytest.raises(sc.SceneError):
        sc.loads(TINY_DAM, over)
    assert list(validator.iter_errors(_with(over))), over
