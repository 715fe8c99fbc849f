"""Temperature-dependent dynamic viscosity, eq (3) of Zhang et al. 2017 (Seeton 2006, Tribology
Letters 22(1), 67-78; the Walther / ASTM D341 form):

    log10( log10( nu + gamma ) ) = q - y log10(T)

with nu the *kinematic* viscosity in mm^2/s (cSt), T in K, gamma the additive constant (0.7 in
ASTM D341; the paper quotes 0.6-0.9), q and y fitted per liquid. Both logarithms are base 10.
The dynamic viscosity is mu = rho nu 1e-6 [Pa s] with rho [kg/m^3] the liquid's rest density.
(The paper writes mu where the correlation is defined for nu; we keep the correlation's own
variable and convert, so that published (q, y) of lubricants carry over unchanged.)

``fit_seeton`` finds (q, y) (and optionally gamma) from (T, mu) data, least squares of the relative
viscosity error. ``PRESETS`` are fits to published data, each with its source. Note the form needs
nu + gamma > 1 mm^2/s: water above ~60 C (nu < 0.47 mm^2/s) is representable only with gamma near 0.9.

Force: the Morris, Fox & Zhu 1997 laminar term with per-particle mu (``viscosity_morris1997.viscosity_i``),
    a_i = sum_j m_j (mu_i + mu_j) / (rho_i rho_j) x_ij . grad W_ij / (|x_ij|^2 + 0.01 h^2) v_ij,
boundary particles at rest entering with psi_b / rho0 and (mu_i + mu_b). Explicit: stable for
dt <= 0.125 rho l^2 / mu_max (Morris 1997 eq 23, l = h/2 the smoothing length). The solver picks the
step before this step's heat transfer, so ``dt_limit`` can only see mu of the temperatures before it;
cooling in the heat stage then raises mu. So ``obtain_viscosity`` checks the limit again with the mu it applies
(from the temperatures after the heat stage, as Algorithm 2 orders it) and, where the step exceeds
it, sub-cycles the viscous term: n = ceil(dt / limit) explicit substeps of dt / n on the velocity
(positions held), the result handed on as the non-pressure acceleration. The diagnostic
``visc_substeps`` counts them (1: the step was within the limit).
"""
import math

import numpy as np
from ..stages import Stage
from dataclasses import dataclass

from ..params import param as _f
from .viscosity_morris1997 import Morris1997Params


def seeton_mu_i(i, T, q, y, gamma, rho0, mu_min, mu_max, mu):
    """mu_i [Pa s] from the particle's temperature T_i [K] by eq (3) with (q, y, gamma) and density
    rho0 [kg/m^3], clamped to [mu_min, mu_max] (writes mu[i])."""
    Ti = T[i]
    if Ti <= 0.0:
        mu[i] = mu_max
        return
    e = q - y * math.log10(Ti)  # log10 log10 (nu + gamma)
    if e > 2.5:  # log10(nu + gamma) > 316: beyond any double; the clamp takes over
        mu[i] = mu_max
        return
    v = rho0 * (10.0 ** (10.0 ** e) - gamma) * 1e-6  # nu [mm^2/s] -> mu [Pa s]
    mu[i] = mu_min if v < mu_min else (mu_max if v > mu_max else v)


def seeton_mu(T, q, y, gamma, rho, mu_min=0.0, mu_max=np.inf):
    """Host helper: mu [Pa s] at temperatures T [K] (array), the same arithmetic as seeton_mu_i."""
    T = np.atleast_1d(np.asarray(T, float))
    rho = np.broadcast_to(np.asarray(rho, float), T.shape)
    out = np.empty_like(T)
    for i in range(T.size):
        seeton_mu_i(i, T, q, y, gamma, float(rho[i]), mu_min, mu_max, out)
    return out


def fit_seeton(T, mu, rho, gamma=0.7):
    """(q, y, gamma) of eq (3) fitted to temperatures T [K] and dynamic viscosities mu [Pa s] of a liquid
    of density rho [kg/m^3] (scalar or per point). Needs >= 2 distinct temperatures.

    Start: linear least squares of log10 log10(nu + gamma) on log10 T. Then (q, y) are refined by
    least squares of log(mu_fit / mu_data), i.e. of the relative viscosity error, which is what the
    validation measures. ``gamma=None`` fits gamma as well, within the paper's 0.6-0.9.
    """
    from scipy.optimize import least_squares
    T = np.asarray(T, float)
    mu = np.asarray(mu, float)
    rho = np.broadcast_to(np.asarray(rho, float), T.shape)
    if T.size < 2 or np.unique(T).size < 2:
        raise ValueError("fit_seeton: needs at least two distinct temperatures")
    if np.any(T <= 0) or np.any(mu <= 0):
        raise ValueError("fit_seeton: temperatures [K] and viscosities [Pa s] must be > 0")
    nu = mu / rho * 1e6  # mm^2/s
    g0 = 0.9 if gamma is None else float(gamma)
    if np.any(np.log10(nu + g0) <= 0):
        raise ValueError(f"fit_seeton: nu + gamma must exceed 1 mm^2/s for eq 3 (gamma = {g0}, min nu = "
                         f"{nu.min():.3g} mm^2/s)")
    A = np.stack([np.ones_like(T), -np.log10(T)], axis=1)
    (q, y), *_ = np.linalg.lstsq(A, np.log10(np.log10(nu + g0)), rcond=None)

    def resid(p):
        g = g0 if gamma is None and len(p) == 2 else (p[2] if len(p) == 3 else g0)
        e = np.clip(p[0] - p[1] * np.log10(T), -20.0, 2.4)
        return np.log(np.maximum(10.0 ** (10.0 ** e) - g, 1e-300) / nu)

    if gamma is None:
        r = least_squares(resid, [q, y, g0], bounds=([-np.inf, -np.inf, 0.6], [np.inf, np.inf, 0.9]))
        return float(r.x[0]), float(r.x[1]), float(r.x[2])
    r = least_squares(resid, [q, y])
    return float(r.x[0]), float(r.x[1]), float(gamma)


#: Published (T [K], mu [Pa s]) data; rho [kg/m^3] converts mu to nu for eq (3).
PRESETS = {
    "water": dict(
        T=[273.15, 283.15, 293.15, 303.15, 313.15, 323.15, 333.15, 343.15, 353.15, 363.15, 373.15],
        mu=[1.7916e-3, 1.3059e-3, 1.0016e-3, 0.7972e-3, 0.6527e-3, 0.5465e-3, 0.4660e-3, 0.4035e-3,
            0.3540e-3, 0.3142e-3, 0.2816e-3],
        rho=[999.84, 999.70, 998.21, 995.65, 992.22, 988.03, 983.20, 977.76, 971.79, 965.31, 958.35],
        source="liquid water at 0.1 MPa, 0-100 C: viscosity and density as tabulated in the CRC Handbook of "
               "Chemistry and Physics (viscosity after Kestin, Sokolov & Wakeham 1978, J. Phys. Chem. Ref. "
               "Data 7, 941)"),
    "glycerol": dict(
        T=[273.15, 283.15, 293.15, 303.15, 313.15, 323.15, 333.15, 343.15, 353.15, 363.15, 373.15],
        mu=[12.070, 3.900, 1.410, 0.612, 0.284, 0.142, 0.0813, 0.0506, 0.0319, 0.0213, 0.0148],
        rho=1261.0, range=(303.15, 373.15),
        source="pure glycerol, 0-100 C (fitted over 30-100 C: over 0-100 C the two-parameter form misses "
               "glycerol's curvature by up to 12 %, shown in reports/seeton_curves.nc): Segur & Oberstar 1951, Ind. Eng. Chem. 43, 2117 (viscosity); "
               "density 1261 kg/m^3 (20 C) taken constant"),
    "basalt_fuji1707": dict(
        T=[1403.15, 1503.15], mu=[1950.0, 52.0], rho=2700.0,
        source="1707 basalt of Fuji volcano, subliquidus concentric-cylinder measurement, 52 Pa s at "
               "1230 C and 1950 Pa s at 1130 C (crystallinity 0-24 %): J. Mineral. Petrol. Sci. / "
               "JAMPEG 2004 abstract (jstage 2004_0_12); density 2700 kg/m^3 assumed. Two points "
               "determine (q, y) exactly"),
    "shoshonite_vulcanello": dict(
        T=[1381.0, 1539.0], mu=[15320.0, 131.0], rho=2600.0,
        source="shoshonitic lava of Vulcanello (Aeolian Islands), effective viscosity 131 Pa s at 1539 K "
               "(crystal free) to 15320 Pa s at 1381 K (~14 vol% crystals): Vetere, Sato, Ishibashi, "
               "De Rosa & Donato 2013, J. Mineral. Petrol. Sci. 108, 144-160; density 2600 kg/m^3 assumed. "
               "Two points determine (q, y) exactly"),
}


def preset(name):
    """(q, y, gamma, rho) fitted to a preset's data within its declared temperature range (gamma
    fitted in 0.6-0.9 where that leaves more than two points, else 0.7)."""
    p = PRESETS[name]
    T = np.asarray(p["T"], float)
    lo, hi = p.get("range", (T.min(), T.max()))
    sel = (T >= lo) & (T <= hi)
    rho = np.broadcast_to(np.asarray(p["rho"], float), T.shape)
    q, y, g = fit_seeton(T[sel], np.asarray(p["mu"], float)[sel], rho[sel], None if sel.sum() > 2 else 0.7)
    return q, y, g, float(np.mean(rho[sel]))



SEETON_PRESETS = ("", "water", "glycerol", "basalt_fuji1707", "shoshonite_vulcanello")


@dataclass
class Seeton2006Params(Morris1997Params):
    """[effects.viscosity] with model = "seeton2006": the keys of morris1997 and these."""
    model: str = _f("seeton2006", "-", "viscosity model: constant mu (morris1997) or mu(T) by eq 3 (seeton2006)",
                    choices=("morris1997", "seeton2006"))
    preset: str = _f("", "-", "seeton2006: (q, y) fitted to the published data of a preset liquid",
                     choices=SEETON_PRESETS)
    q: float = _f(0.0, "-", "seeton2006: q of eq 3 (log10 log10(nu[cSt] + gamma) = q - y log10 T[K])",
                  lo=-100.0, hi=100.0)
    y: float = _f(0.0, "-", "seeton2006: y of eq 3", lo=-100.0, hi=100.0)
    gamma: float = _f(0.7, "-", "seeton2006: additive constant gamma of eq 3 (0.6-0.9 per the paper)",
                      lo=0.6, hi=0.9)
    mu_min: float = _f(1e-6, "Pa s", "seeton2006: lower clamp of mu", lo=0.0, lo_open=True, hi=1e12)
    mu_max: float = _f(1e8, "Pa s", "seeton2006: upper clamp of mu (cold lava)", lo=0.0, lo_open=True, hi=1e12)
    integration: str = _f("explicit", "-", "seeton2006: explicit (dt <= 0.125 rho (h/2)^2 / mu_max) or implicit "
                          "(backward Euler, conjugate gradients; no viscous dt limit)", choices=("explicit", "implicit"))
    cg_tol: float = _f(1e-6, "-", "implicit viscosity: relative residual (mass-weighted norm) to stop at",
                       lo=0.0, lo_open=True, hi=0.1)
    cg_max_iterations: int = _f(200, "-", "implicit viscosity: most CG iterations per step", lo=1, hi=100000)
    pressure_coupling: str = _f("split", "-", "implicit viscosity: split (the pressure acceleration is added "
                                "after the solve, undamped) or incremental (the previous step's pressure enters "
                                "the solve: no dt-proportional velocity error in creeping flow; "
                                "physics/viscosity_implicit.py INCREMENTAL)", choices=("split", "incremental"))


class Seeton2006Viscosity:
    """Effect ``[effects.viscosity] model = "seeton2006"``: mu_i = eq (3)(T_i) every step, then the
    variable-mu Morris force. Needs ``[effects.conduction]`` (the temperature field).

    Parameters: ``preset`` (a name in PRESETS) or ``q``, ``y`` [-]; ``gamma`` [-]; ``mu_min``,
    ``mu_max`` [Pa s] (clamp); ``wall`` ("no_slip": wall term with mu_i + material.boundary_viscosity,
    "free_slip": none);
    ``integration`` "explicit" (dt <= 0.125 rho0 (h/2)^2 / max mu) or "implicit" (backward Euler by
    CG, physics/viscosity_implicit.py: no viscous dt limit) with ``cg_tol``, ``cg_max_iterations`` and
    ``pressure_coupling`` ("split" or "incremental", physics/viscosity_implicit.py INCREMENTAL).
    Fields: mu [Pa s].
    """
    Params = Seeton2006Params

    key = "viscosity"
    model = "seeton2006"
    diag_units = {"cg_iterations": ("1", "conjugate-gradient iterations of the implicit viscosity solve"), "cg_residual": ("1", "relative residual (mass-weighted) at the end of the implicit viscosity solve"), "visc_substeps": ("1", "explicit viscous substeps of the step (1: the step was within the viscous limit)")}
    stage = "viscosity"
    fields = {"mu": (1, "float64", "Pa s", "dynamic viscosity")}

    def __init__(self, scene, params):
        self.rho0 = scene.material.rest_density
        self.gamma = params.gamma
        if params.preset:
            self.q, self.y, self.gamma, _ = preset(params.preset)
        else:
            self.q, self.y = params.q, params.y
        self.mu_min, self.mu_max = params.mu_min, params.mu_max
        self.mu_b = scene.material.boundary_viscosity
        self.wall = 1 if params.wall == "no_slip" else 0
        self._mu_max_now = params.mu_max
        self.implicit = params.integration == "implicit"
        self.cg_tol, self.cg_max = params.cg_tol, params.cg_max_iterations
        self.incremental = params.pressure_coupling == "incremental"
        if self.implicit and self.incremental:
            # the solve reads the last accepted pressure (p, pb): a redone step must see it again, not the
            # rejected try's (the solver puts back what an effect before the pressure solve declares)
            self.writes, self.bnd_writes = ("p",), ("pb",)
        self._cg_work = {}  # the implicit solve's slot factors (physics/viscosity_implicit.py), kept between steps
        if self.implicit:
            from .viscosity_implicit import SCRATCH
            self.scratch = dict(SCRATCH)
            self.diag_names = ("cg_iterations", "cg_residual")
        else:
            self.scratch = {"visc_u": (3, "float64", "m s-1", "viscous substeps: velocity"),
                            "visc_a": (3, "float64", "m s-2", "viscous substeps: acceleration")}
            self.diag_names = ("visc_substeps",)
        self._cg = (0, 0.0)
        self._substeps = 1

    def mu_of(self, T):
        """mu [Pa s] at temperature(s) T [K] (host helper for reports and tests)."""
        return seeton_mu(T, self.q, self.y, self.gamma, self.rho0, self.mu_min, self.mu_max)

    def _update_mu(self, ctx):
        f, b = ctx.f, ctx.backend
        b.seeton_mu(f["T"], self.q, self.y, self.gamma, self.rho0, self.mu_min, self.mu_max, f["mu"])
        if "phase" in f:  # frozen solid lava: see phase_solenthaler2007.mask_solid_i
            b.mask_solid(f["phase"], f["mu"])

    def _limit(self, ctx, mu_max):
        """Morris 1997 eq 23 [s] with the largest pair viscosity: mu_max, or mu_b at a no-slip wall if larger.
        NaN when mu is not finite (the solver then stops with a SimulationError)."""
        if not math.isfinite(mu_max):
            return float("nan")
        mu = max(mu_max, self.mu_b) if self.wall and ctx.n_boundary else mu_max
        return 0.125 * self.rho0 * (0.5 * ctx.h) ** 2 / max(mu, 1e-300)

    def dt_limit(self, ctx):
        if self.implicit or "mu" not in ctx.f or "T" not in ctx.f:
            return float("inf")
        self._update_mu(ctx)
        self._mu_max_now = ctx.backend.min_max(ctx.f["mu"])[1] if ctx.n_fluid else 0.0  # NaN kept
        return self._limit(ctx, self._mu_max_now)

    def setup(self, ctx):
        """mu of the initial temperatures, so that the fields written at t = 0 hold it."""
        if "mu" in ctx.f and "T" in ctx.f and ctx.n_fluid:
            self._update_mu(ctx)

    def obtain_viscosity(self, ctx):
        f, s = ctx.f, ctx.s
        b = ctx.backend
        self._update_mu(ctx)  # from the temperature after this step's heat transfer (Algorithm 2)
        if self.implicit:
            from .viscosity_implicit import solve
            self._cg = solve(ctx, f["mu"], self.mu_b, self.wall, self.cg_tol, self.cg_max, self._cg_work,
                             self.incremental)
            return
        dt = ctx.dt_next
        mu_applied = b.min_max(f["mu"])[1] if ctx.n_fluid else 0.0  # NaN kept (mean_max skips it on the CPU)
        lim = self._limit(ctx, mu_applied)
        if not lim > 0.0:
            from ..solver import SimulationError
            raise SimulationError(f"effects.viscosity: viscosity {mu_applied} Pa s is not finite at t = {ctx.t:.6g} s "
                                  f"(step {ctx.step_count}): the temperature field blew up")
        self._substeps = n = max(1, math.ceil(dt / lim * (1.0 - 1e-12))) if dt > 0 else 1
        if n == 1:
            b.viscosity_var(f["x"], f["v"], f["m"], s["rho"], f["mu"], self.mu_b, self.wall, self.rho0, ctx.nb,
                            ctx.bnd, ctx.h, s["a_np"])
            return
        # n explicit substeps of dt / n on the velocity: u <- u + dt/n (a_visc(u) + a_np), u starting at v,
        # so n = 1 would be exactly the branch above (the viscous term evaluated at the step's velocity)
        u, a = s["visc_u"], s["visc_a"]
        b.cg_copy(f["v"], u)
        for _ in range(n):
            b.fill_vec(a, (0.0, 0.0, 0.0))
            b.viscosity_var(f["x"], u, f["m"], s["rho"], f["mu"], self.mu_b, self.wall, self.rho0, ctx.nb,
                            ctx.bnd, ctx.h, a)
            b.axpy(dt / n, a, u)
            b.axpy(dt / n, s["a_np"], u)
        b.cg_accel(f["v"], u, dt, s["a_np"])  # a_np = (u - v) / dt

    def diagnostics(self, ctx):
        if self.implicit:
            return {"cg_iterations": self._cg[0], "cg_residual": self._cg[1]}
        return {"visc_substeps": self._substeps}


#: the per-particle stages of this module (volcano_sph/stages.py generates their launchers)
STAGES = (Stage(seeton_mu_i, over="T"),)

#: the effects of this module (volcano_sph/effects.py discovers them)
EFFECTS = (Seeton2006Viscosity,)
