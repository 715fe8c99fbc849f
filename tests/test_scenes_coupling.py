"""The paper's scenes: casa.toml and eruption.toml load and run; eruption --scale paper builds the
paper's particle counts (Table 2: ~1.3 M lava, ~3.0 M mountain); scale and override errors."""
import re
from pathlib import Path

import numpy as np
import pytest

from volcano_sph import scene as sc
from volcano_sph.cli import main
from volcano_sph.plan import plan
from volcano_sph.solver import Solver

CASES = Path(__file__).resolve().parents[1] / "cases"


def test_eruption_paper_scale_has_the_papers_counts(capsys):
    # one build of the paper-scale scene (~3 M terrain particles, ~40 s), read through the CLI
    assert main(["plan", str(CASES / "eruption.toml"), "--scale", "paper"]) == 0
    out = capsys.readouterr().out
    lava = re.search(r"from vents = ([\d,]+);", out)
    mountain = re.search(r"mountain ([\d,]+);", out)
    assert lava and mountain, out
    assert int(lava.group(1).replace(",", "")) == pytest.approx(1.3e6, rel=0.1)
    assert int(mountain.group(1).replace(",", "")) == pytest.approx(3.0e6, rel=0.1)


def test_plan_counts_what_the_solver_builds():
    # the default scale: plan's counts against the particles a Solver actually holds
    S = sc.load(CASES / "eruption.toml")
    c = plan(S)
    s = Solver(S)
    assert c["mountain"] == s.n_boundary > 0 and c["lava_initial"] == s.n_fluid


def test_unknown_scale_is_one_clear_error(capsys):
    assert main(["plan", str(CASES / "eruption.toml"), "--scale", "huge"]) == 2
    assert "scale: 'huge' is not defined in this scene; defined: paper" in capsys.readouterr().err


def test_indexed_and_broadcast_overrides():
    s = sc.load(CASES / "eruption.toml", {"emitter[0].speed": 3.0, "emitter.duration": 0.5})
    assert s.emitter[0].speed == 3.0 and s.emitter[0].duration == 0.5
    with pytest.raises(sc.SceneError, match=r"emitter\[3\].speed: emitter has no item 3"):
        sc.load(CASES / "eruption.toml", {"emitter[3].speed": 3.0})


def test_eruption_runs_every_effect():
    s = Solver(sc.load(CASES / "eruption.toml"))
    names = [e.stage for e in s.effects]
    assert names == ["heat", "cooling", "state_transition", "viscosity", "smoke", "collision"]
    assert s.stage_names[0] == "emission" and s.n_fluid == 0
    for _ in range(60):
        s.step()
    assert s.n_fluid > 200 and s.smoke.n > 0
    h = s.fluid_host(["x", "T"])
    assert np.all(np.isfinite(h["x"])) and h["T"].max() <= 1450.0 + 1e-9
    # measured 0.0045 (predicted max compression of the committed state, eta = 0.01 on the mean);
    # the bound fails when the vent disc is sampled at 0.9 r0 (emitter spacing bug): 0.0098
    assert max(s.diag["pred_err_max"]) < 0.008, max(s.diag["pred_err_max"])


def test_casa_runs():
    s = Solver(sc.load(CASES / "casa.toml", {"solver.particle_spacing": 0.08}))
    for _ in range(20):
        s.step()
    assert np.all(np.isfinite(s.fluid_host(["x"])["x"])) and sum(s.diag["n_contact"]) > 0
