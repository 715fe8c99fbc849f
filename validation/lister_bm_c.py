"""BM-C of the lava-flow benchmark series (Dietterich et al. 2017): a viscous current fed at a constant
flux from a point source on an inclined plane, against Lister's silicone-oil experiment on a 2.5 degree
slope (Lister 1992, JFM 242, 631-653; six outlines, ../shared/LAVA_BENCHMARKS.md) and against the two
limits of Lister's lubrication theory: the axisymmetric constant-flux law at early times and x_N ~
t^(7/9) downslope at late times. The whole solver: vent, PCISPH pressure, implicit viscosity, no-slip
plane, at Re << 1.

Similarity (lubrication theory on a plane inclined at theta, x downslope, y across, h normal to it):

    h_t + (g sin(theta) / 3 nu) (h^3)_x = (g cos(theta) / 3 nu) div(h^3 grad h),   flux Q at the origin.

With H = L tan(theta), L = (3 nu Q / (g sin(theta) tan(theta)^3))^(1/4) and T = L^3 tan(theta) / Q every
coefficient is 1 and the flux is 1: the current is one universal function of (x / L, y / L, t / T)
while the lubrication approximation holds (aspect ratio H / L = tan(theta) << 1, Re << 1). At t << T
it is the axisymmetric current of validation/huppert_bm_a.py (r_N / L = 0.715 (t / T)^(1/2)); at
t >> T it runs downslope, x_N ~ t^(7/9), y_max ~ t^(1/3) (Lister 1992). Lister's outlines, mapped
with the experiment's own L and T (Q = 1.48e-6 m^3/s, nu = 1.13e-3 m^2/s, theta = 2.5 degrees: L =
0.109 m, T = 38.1 s), are at t / T = 0.84, 1.55, 3.20, 7.10, 12.7, 19.1.

What was changed, and why (the cost of the experiment itself). In units of l = (3 nu Q / g)^(1/4) the
fed volume is Q t = (t / T) l^3 / tan(theta)^2: at 2.5 degrees, 19 T are 1.0e4 l^3, 6.4e5 particles at
l / 4 over 8e5 steps (the pressure solve's step, BM-A's), years of 2-core time; even t / T = 1.55 is
4.4 h at l / 4. Both the volume and the number of time units scale as 1 / tan(theta)^2, so:
- the slope: theta = 10 degrees instead of 2.5 (the experiment's 2.5-degree outlines are compared in
  Lister's similarity variables, in which they are one curve for every theta). The aspect ratio
  (mean thickness inside the outline / y_max) scales as tan(theta): measured 0.18 / 0.13 / 0.09 / 0.06
  at the four outlines (``aspect_at_outlines``; the experiment's, at 2.5 degrees, about a quarter of
  that), 0.20-0.25 in the early window (0.4-0.6 T, the dome over the vent). The lubrication
  corrections, O(aspect^2), are thus ~3.5 % at the first outline, ~2 % at the second and < 1 % from
  the third: the systematic error that the scaling adds to the comparison, largest at early times;
- the duration: one run (l / 4) to t / T = 7.2 (the first four outlines), the others to 3.3 (the first
  three; quick: 1.6, the first two), not 19 (a run's cost grows as t^2, particles x steps: the long run
  to the fifth outline, 12.7 T, would take ~(12.7 / 7.2)^2 = 3.1x its 231 s, +8 min, to the sixth +23
  min, each with a domain reaching further downslope; the four benchmarks took 30.7 of issue 16's 40
  min at 6a2d5dc, on a machine that varies +-30 %): the late exponent is fitted over t / T in [3.2, 7.1] (the
  third to the fourth outline), where the data give 0.748 (7/9 = 0.778 is the limit t >> T, which the
  experiment itself reaches only near its end: 0.76 over [7.1, 19]);
- the flux, as BM-A: Lister's fluid (rho 970 kg/m^3, nu 1.13e-3 m^2/s), Q = g l^4 / (3 nu) with Q /
  (l nu) = 1 (Lister: 0.28), l = 7.3 mm. The current's Re = U H / nu with the downslope speed U =
  g sin(theta) H^2 / (3 nu) is sin(theta) Q / (l nu) = 0.17 at most (measured: ``reynolds``).
Vent, floor, viscosity, time step and the isothermal set-up are validation/huppert_bm_a.py's (its
docstring): a disc of radius l / 2 in the plane delivering exactly Q, a 2-layer no-slip plane, seeton2006
with y = 0 (one nu at every T), implicit viscosity with incremental pressure coupling, dt_max = 0.08
sqrt(r0 / g). The plane is the floor z = 0 and gravity is tilted, (g sin(theta), 0, -g cos(theta)): the
same problem in the plane's frame. The domain (-2.5 L .. 5.6 L downslope, +-2.8 L across, 12 l high)
holds the current to the end (particles_clamped, 0 asked). Splashes: now and then the vent (lifting
the column above it while it is blocked, volcano_sph/emitter.py) throws a particle off the top of the
dome at several times its jet speed. ``speed_max_ratio`` (the fastest particle at the samples against
the jet speed) is 1.4-2.6x in every run but l / 3 at dt / 4 (5.1x) with the inflow piston (revision
4455180); before it, a step-by-step trace at l / 5 saw 0.66 m/s at 1.2 T against a 0.18 m/s jet, such
particles flew up to 4 l high and landed up to 1.5 L upslope, where they stick to the no-slip plane
(with the domain first tried, -1.5 L upslope, one was held at its box). The outline ignores them (a
single particle is below the threshold thickness), and the criterion still asks that none reach the box.

The outline. Lister drew the edge of the oil; a particle current has a ragged one-particle rim. The
plan is binned in square columns of side 2 r0 (thickness = particles x r0^3 / column area) and the
outline is where that thickness falls to H_STAR H = 0.3 H, interpolated between columns as in BM-A:
x_N the largest x along any row of columns, y_max the largest half-width (the outermost |y| of the
outline on either side, any column of x), the upslope extent the smallest x. The threshold's own bias
is small downslope: at the nose the lubrication front is a shock with h^3 ~ 3 c (x_N - x), c the
front speed in the similarity variables (measured 0.45-0.65), so h = 0.3 H lies 0.015-0.02 L behind
the edge (0.5 % of x_N at the fourth outline, ~2 % at the first). Across the slope the edge spreads by
diffusion only and the threshold lies further inside it: in the axisymmetric profile at xi* = 0.965
of r_N (3.5 %). The NRMSE compares the threshold outline with Lister's edge uncorrected, so y_max's
carries that bias (the early ratio corrects it: it compares with xi* r_N). Upslope the current is
thinnest and its edge most diffusive: the threshold's upslope extent is 3-11 % (RMS, l / 3-5) short of
the data, the outermost particle within 0-13 % of it (``model_x_back_outer``; it also marks splashes;
both with the inflow piston, 4455180; before it, 16-25 % and up to 24 %). The outermost-particle values
are reported beside every threshold value.

Early downslope front. At the first outline x_N is ahead of the data by 6.4 / 7.5 / 1.9 % at l / 3, 4, 5
(4455180; not monotone in r0; the l / 6 trial run: 4.9 %), -3 to +0.1 % by the third. The start is a dome over the vent (aspect ~1, not a
thin current), whose collapse BM-A excludes with its 50 tau window; here it collapses downslope. With
the range normalisation an early error weighs little in the NRMSE: compare relative_rms_x_front.
tests/test_validation.py checks the outline on a lattice filled to a known shape.

Measured per resolution r0 = l / 3, l / 4, l / 5, l / 6 (quick: l / 3 to 1.6 T), every 0.1 T and at each
outline's t / T: x_N, y_max and the upslope extent (threshold and outermost particle), their NRMSE
against the outlines each run reaches (RMSE / (max - min of the data), LAVA_BENCHMARKS.md's
normalisation; also over the three every resolution reaches, ``*_common``, the dt / 2 runs over those
of the three they reach), the late exponent of x_N (log-log
fit over t / T in [3.2, 7.1], the long run) against the data's over the same span, the early
half-width against the axisymmetric law (the mean of the outline's y_max / (xi* 0.715 (t / T)^(1/2)
L) over t / T in [0.4, 0.6], BM-A's xi* = 0.965 for the threshold), the delivered volume against Q t,
Re, the aspect ratio (mean thickness of the columns inside the outline / y_max), the particles across
that mean thickness (fewest from 0.4 T), steps and wall time; dt convergence: below.
The upslope extent is given for two outlines only, whose range (0.11 L) makes an NRMSE meaningless:
its RMS relative error is reported, not judged.
Particles across: LAVA_BENCHMARKS.md asks the current to span >= 6 particles across its thickness. The
current is 1.0-1.6 l thick at its thickest column (over the vent and along the axis) and thinner towards
its rim: the mean thickness inside the outline is ~0.6 l (``particles_across``: 1.8 / 2.3 / 2.9 at l / 3, 4,
5 with the inflow piston, revision 4455180). The thickest column is what the criterion judges (BM-A
judges its central thickness the same way): at l / 5 it had 5.0 particles at its thinnest sample from
0.4 T (5.25-7.5 after it; 4455180), so l / 6 was added as the finest resolution, to 3.3 T (a trial run
at 4455180: 7.0 at its thinnest sample). The mean thickness would need ~l / 10 for 6 particles,
~(10 / 4)^4 = 40x the cost of the l / 4 run (hours on 2 cores; the case's share of the 40 min budget is
~13-16 min): it is reported, not judged.
dt / 2 (issue 16 item 5). Full mode runs l / 3 and l / 4 again at dt / 2 to 3.3 T (both judged: the
coarsest, as in BM1 and BM-A, and the long run's resolution; before revision 6a2d5dc l / 4 ran to 1.6 T
only and was reported), l / 3 at
dt / 4 to 3.3 T (reported: has x_N converged at dt / 2?) and l / 3 at 0.99 dt (the control, below); every one
keeps the base step as shifting's time_scale. Reported per pair (``dt_pair``: l / 3, l / 4):
``dt_halving_bias`` (the mean over the samples from 0.4 T of the relative change of x_N), its RMS
``dt_halving_change``, ``dt_halving_change_fit`` (the power laws fitted from 0.4 T), the mean over
0.4-1.6 T and over 1.6-3.3 T (``dt_halving_bias_early`` / ``_late``: a mean over the whole window would
hide an early change that a late one cancels; reported, not judged: a half-window mean resolves only
about +-1 %: at 6a2d5dc the control moved them by -0.57 / +0.40 %, dt / 4 against dt / 2 at l / 3 by
+0.12 / +1.35 %), the change per sample
``dt_halving_relative``; the same for dt / 4 against dt / 2 (``dt_quarter_*``) and for the control
(``dt_control_*``); the figure's last panel draws them.
What the split shows (6a2d5dc): at l / 4, dt / 2 moves x_N by +1.48 % on average over 0.4-1.6 T (up to
+5.5 % at 0.6 T, 13 of 15 samples >= 0), while the dome over the vent collapses downslope, and by
+0.11 % after; at l / 3 by -0.56 / -0.39 %. The early window at l / 4 is above the 1 % and above the
half-window noise; the whole-window mean that is judged (+0.73 %) dilutes it. This is a miss of the
start-up, stated here and in the README row, not a pass.
What is judged is the mean change, within 1 % (DT_TOL). Its RMS is not: the outline's sample-to-sample
noise (the 2 r0 columns quantise x_N by up to 0.6 r0, 2-4 % of x_N before 1.6 T, and a particle current
responds to any perturbation by rearranging) sets the RMS's floor at 1-2 % at l / 3 between runs that
agree on average, so an RMS criterion could not pass at any dt. Measured in a diagnosis of this case
(l / 3 to 3.3 T, shifting on, git revision ceb7f38): dt / 4 against dt / 2 RMS 2.1 %, mean +0.30 %;
dt / 2 at 0.99 and 0.98 of its own step against dt / 2: RMS 1.8 / 2.1 %, mean -0.38 / -0.00 %; the base
step at 0.99 / 0.98 / 0.97 dt against dt: mean -0.76 / -1.06 / +0.28 %. A single pair's mean thus resolves
about +-0.5 %, enough to judge 1 %.
What the diagnosis found, and what changed. Before the vent's inflow zone became a piston inside the
pressure solve (volcano_sph/emitter.py, InflowPiston; revision 9668795 and before), the base step at l / 3
lay outside the range in which x_N had converged: dt / 2 moved x_N by -1.9 % on average (largest, -2 to
-2.7 %, at 0.7-1.5 T while the dome over the vent collapses downslope), dt / 4 by a further +0.3 %;
against dt / 4 the four runs at 0.97-1.0 dt were +1.3 % ahead on average, the three at 0.49-0.5 dt -0.4
%; at l / 4 (to 3.3 T) dt / 2 moved it by -0.9 %, and at dt / 4 the vent threw a particle 2.5 L upslope
at 6x the jet speed (clamped at the box). Not the cause (each against that dt / 4 run, mean from 0.4 T,
the base step +1.7 %): PCISPH's tolerance (eta = 3e-3 gave a bit-identical run, its minimum of three
corrections already meets it; 3e-4: +1.1 %), more corrections (at least 8: +2.1 %), the vent's wait of 5
blocked steps before it lifts a submerged column (3 or 10 steps: +1.2 / +0.9 %), particle shifting
(without it dt / 2 still moved x_N by -1.7 %; it did before shifting was added, 28a7768); the split
viscous coupling narrowed it (dt / 2: -0.9 %). The cause was the vent: its zone started each step at jet
speed and the step's viscosity and pressure then slowed it by an amount set by dt, so under the dome the
vent was blocked in 1164 / 1033 / 246 steps at dt / (dt / 2) / (dt / 4) and let most layers in through
the column lift at dt, few at dt / 4. With the piston (blocked 216 / 244 / 265 steps) the diagnosis gave
dt / 2 -0.5 % on average at l / 3 (RMS 1.6 %); this report has the numbers of the runs above.
Like every run, the dt / 4 run and the control must hold the
regime (no particle clamped, Re, aspect x Re) and the volume.
Criterion (full): NRMSE of x_N and of y_max < 10 % (Dietterich's good fit) at the finest resolution
(three outlines) and in the long run (four), the long run's late exponent within 0.05 of the data's,
the finest's early half-width within 10 % of the axisymmetric law and >= 6 particles across its
thickest column from 0.4 T (BM-A's central thickness; the mean thickness has ~3, reported); x_N at
dt / 2 within 1 % (the mean relative change from 0.4 T, at l / 3 and at l / 4); every run: volume within 1 % (or 3 vent layers) of Q t at every
sample from 0.4 T, no particle clamped to the domain, Re < 0.3 and aspect x Re < 0.05 (BM-A's
thin-film inertia bound; BM-A's aspect bound 0.15 is not asked, the dome exceeds it until ~1.3 T
at this slope: see above). Quick: at the two outlines x_N within 9 % and y_max within 7 % of the data (RMS relative;
measured 5.5 % and 5.6 % with the inflow piston, 6.6 % and 3.3 % before), the volume, no clamped particle, Re.

Particle shifting (``[effects.shifting]`` with its defaults, physics/shifting_lind2012.py) is on, with
the one setting BM1 chose (validation/huppert_bm1.py) for every lava benchmark. Numbers quoted in
this docstring were measured without it (revision 28a7768 and before) unless marked; the report and
its README row hold the current ones.
"""
import math
import time

import numpy as np
import xarray as xr

from validation import huppert_bm_a as bma
from volcano_sph import scene as sc
from volcano_sph.emitter import OWED_MAX, disc_template
from volcano_sph.solver import Solver

CASE = "lister_bm_c"
SOURCES = ["validation/figures.py", "validation/huppert_bm_a.py"]  # besides volcano_sph/ (provenance)

RHO = 970.0  # kg/m^3 (Lister's silicone oil)
NU = 1.13e-3  # m^2/s
G = 9.81  # m/s^2
THETA = math.radians(10.0)  # the slope of the runs (the experiment's: 2.5 degrees)
RE_Q = 1.0  # Q / (l nu): sets the scaled flux
ELL = (3.0 * NU ** 2 * RE_Q / G) ** (1.0 / 3.0)  # m, l = (3 nu Q / g)^(1/4)
Q = G * ELL ** 4 / (3.0 * NU)  # m^3/s
TAU = ELL ** 3 / Q  # s
VENT_RADIUS = 0.5 * ELL  # m

# the experiment (Lister 1992 as in ../shared/LAVA_BENCHMARKS.md)
THETA_EXP = math.radians(2.5)
Q_EXP = 1.48e-6  # m^3/s
NU_EXP = 1.13e-3  # m^2/s
LISTER = np.array([  # t [s], downslope front x_N [m], upslope extent [m] (nan: not given), max half-width [m]
    [32.0, 0.0967, -0.053, 0.070],
    [59.0, 0.1455, -0.065, 0.092],
    [122.0, 0.2446, np.nan, 0.128],
    [271.0, 0.4442, np.nan, 0.180],
    [486.0, 0.6920, np.nan, 0.226],
    [727.0, 0.9431, np.nan, 0.263]])


def slope_scales(theta, q, nu, g=G):
    """Lister's (L, H, T) [m, m, s] for a plane at theta [rad], flux q [m^3/s], viscosity nu [m^2/s]."""
    L = (3.0 * nu * q / (g * math.sin(theta) * math.tan(theta) ** 3)) ** 0.25
    return L, L * math.tan(theta), L ** 3 * math.tan(theta) / q


L_S, H_S, T_S = slope_scales(THETA, Q, NU)  # the runs' scales
L_EXP, H_EXP, T_EXP = slope_scales(THETA_EXP, Q_EXP, NU_EXP)  # the experiment's


def data_scaled():
    """Lister's outlines in the similarity variables: (t / T, x_N / L, upslope / L, y_max / L)."""
    d = LISTER.copy()
    d[:, 0] /= T_EXP
    d[:, 1:] /= L_EXP
    return d


T_END = 7.2  # in T: the long run (the first four outlines; quick: 1.6)
SHORT_END = 3.3  # in T: the other runs (the first three outlines)
LATE = (3.198, 7.104)  # t / T of the late-exponent fit: the third and fourth outlines (data_scaled())
EARLY = (0.4, 0.6)  # t / T of the early half-width
EVERY = 0.1  # in T between samples
H_STAR = 0.3  # outline thickness, in units of H (= l / cos(theta)^(1/4), the axisymmetric scale)
X_LO, X_HI, Y_HALF = -2.5 * L_S, 5.6 * L_S, 2.8 * L_S  # m: the domain in the plane (module docstring: splashes)
TOP = 12.0 * ELL  # m (BM-A's: the start-up column over the vent)
DT_FACTOR = bma.DT_FACTOR
NRMSE_GOOD = bma.NRMSE_GOOD
NRMSE_BEST = bma.NRMSE_BEST
RE_MAX = 0.3
QUICK_X, QUICK_Y = 0.09, 0.07  # quick: RMS relative error of x_N and y_max at the first two outlines (measured 5.5 %, 5.6 % with the inflow piston; 6.6 %, 3.3 % before it)


def vent_speed(r0):
    """Jet speed [m/s] at which the lattice disc of radius VENT_RADIUS delivers Q."""
    return Q / (len(disc_template(VENT_RADIUS, r0, (0.0, 0.0, 1.0))) * r0 ** 2)


def scene_text(r0, dt, t_end, tau=None):
    """The scene at spacing r0 [m], dt_max dt [s], to t_end [s] (module docstring)."""
    h = 2.0 * r0
    mu = NU * RHO
    gx, gz = G * math.sin(THETA), -G * math.cos(THETA)
    return f"""
name = "{CASE}"
[domain]
lower = [{X_LO}, {-Y_HALF}, {-3 * r0 - h}]
upper = [{X_HI}, {Y_HALF}, {TOP}]
gravity = [{gx!r}, 0.0, {gz!r}]
[solver]
particle_spacing = {r0}
max_density_error = 0.01
dt_max = {dt}
end_time = {t_end}
output_interval = {EVERY * T_S}
[material]
rest_density = {RHO}
viscosity = {mu}
boundary_viscosity = {mu}
conductivity = 0.0
heat_capacity = 1000.0
[effects.conduction]
boundary_conductivity = 0.0
[effects.viscosity]
model = "seeton2006"
wall = "no_slip"
q = {bma._q_of_nu(NU)!r}
y = 0.0
mu_min = 1e-4
mu_max = 1e9
integration = "implicit"
pressure_coupling = "incremental"
[effects.shifting]
time_scale = {tau or dt}
[[emitter]]
position = [0.0, 0.0, {0.5 * r0}]
direction = [0.0, 0.0, 1.0]
radius = {VENT_RADIUS}
speed = {vent_speed(r0)!r}
temperature = 300.0
start = 0.0
duration = {1.01 * t_end}
[[boundary]]
# size: along t1 = n x e_x = e_y, then t2 = n x t1 = -e_x (volcano_sph/sampling.py plane)
type = "plane"
point = [{0.5 * (X_LO + X_HI)}, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
size = [{2 * Y_HALF}, {X_HI - X_LO}]
"""


def _res(quick):
    return [ELL / 3] if quick else [ELL / 3, ELL / 4, ELL / 5, ELL / 6]


#: the resolution (in _res) that runs to T_END in full mode; the others stop at SHORT_END
LONG = 1
#: full mode's dt / 2 runs: (index in _res, end in T), each judged (DT_TOL)
DT_PAIRS = ((0, SHORT_END), (LONG, SHORT_END))
#: t / T: the dt / 2 change is also reported over [0.4, DT_SPLIT] and [DT_SPLIT, SHORT_END]
DT_SPLIT = 1.6
#: full mode's control run: the coarsest again at CONTROL dt to SHORT_END, the floor of the dt / 2 measure
#: (a particle current's outline is sensitive to any perturbation; a 1 % change of dt is far too small to
#: change the time-stepping error itself, so what it moves x_N by is that sensitivity, not the step)
CONTROL = 0.99
#: dt / 2 may move x_N by less than this on average from 0.4 T (issue 16 item 5's 1 %): the mean relative
#: change, not its RMS, whose floor from the outline's sample-to-sample noise is 1-2 % at l / 3 between two
#: converged runs (dt / 2 against dt / 4; module docstring)
DT_TOL = 0.01


def _t_end(quick):
    return (1.6 if quick else T_END) * T_S


def sample_times(quick):
    """Sample times [s]: every EVERY T, and each outline inside the run at its t / T."""
    end = _t_end(quick)
    t = np.arange(EVERY, end / T_S + 0.5 * EVERY, EVERY) * T_S
    d = data_scaled()[:, 0] * T_S
    return np.unique(np.round(np.concatenate([t, d[d <= end]]), 12))


def levels(quick):
    lv = [{"name": f"r0=l/{ELL / r:.0f}", "r0": r, "dt": DT_FACTOR * math.sqrt(r / G)} for r in _res(quick)]
    if quick:
        return lv
    for i, x in enumerate(lv):
        x["t_end"] = (T_END if i == LONG else SHORT_END) * T_S
    for i, end in DT_PAIRS:  # the coarsest and the long run's resolution again at dt / 2 (both judged)
        c = lv[i]
        lv.append({"name": c["name"] + " dt/2", "r0": c["r0"], "dt": 0.5 * c["dt"], "t_end": end * T_S, "tau": c["dt"]})
    c = lv[DT_PAIRS[0][0]]
    lv.append({"name": c["name"] + " dt/4", "r0": c["r0"], "dt": 0.25 * c["dt"], "t_end": DT_PAIRS[0][1] * T_S,
               "tau": c["dt"]})  # the judged pair once more halved: is dt / 2 converged?
    lv.append({"name": c["name"] + f" dt*{CONTROL:g}", "r0": c["r0"], "dt": CONTROL * c["dt"],
               "t_end": DT_PAIRS[0][1] * T_S, "tau": c["dt"]})
    return lv


def column_thickness(x, r0, cells=False):
    """(x edges, y edges, thickness [m]) of particles x binned in square columns of side 2 r0 in the
    plane (volume r0^3 each / column area), the grid anchored at the origin (the vent); with
    ``cells`` also each particle's (column x index, column y index)."""
    w = 2.0 * r0
    ix = np.floor(x[:, 0] / w).astype(int)
    iy = np.floor(x[:, 1] / w).astype(int)
    x0, y0 = ix.min() - 1, iy.min() - 1
    nx, ny = ix.max() - x0 + 2, iy.max() - y0 + 2
    cnt = np.zeros((nx, ny))
    np.add.at(cnt, (ix - x0, iy - y0), 1.0)
    res = ((x0 + np.arange(nx + 1)) * w, (y0 + np.arange(ny + 1)) * w, cnt * r0 ** 3 / (w * w))
    return res + ((ix - x0, iy - y0),) if cells else res


def outline(x, r0, level):
    """(x_N, upslope extent, y_max) [m]: the outline where the column thickness falls to ``level`` [m]
    (module docstring)."""
    xe, ye, th = column_thickness(x, r0)
    xc, yc = 0.5 * (xe[1:] + xe[:-1]), 0.5 * (ye[1:] + ye[:-1])
    edge = bma.threshold_front  # the largest coordinate where h falls to level (BM-A's front)
    down = [edge(xc, th[:, j], level) for j in range(th.shape[1])]
    up = [-edge(-xc[::-1], th[::-1, j], level) for j in range(th.shape[1])]
    half = [max(edge(yc, th[i], level), edge(-yc[::-1], th[i, ::-1], level)) for i in range(th.shape[0])]
    return (float(np.nanmax(down)) if np.isfinite(down).any() else float("nan"),
            float(np.nanmin(up)) if np.isfinite(up).any() else float("nan"),
            float(np.nanmax(half)) if np.isfinite(half).any() else float("nan"))


def measure(x, v, r0):
    """The sample of one output time; x, v [m, m/s] of the fluid."""
    xn, up, ym = outline(x, r0, H_STAR * H_S)
    _, _, th, (cx, cy) = column_thickness(x, r0, cells=True)
    occ = th[th >= H_STAR * H_S]  # the columns inside the outline
    # Re of the downslope flow: mean downslope speed x the median thickness, over the particles in
    # columns thicker than 0.5 H (the current, not its rim)
    thick = th >= 0.5 * H_S
    inside = thick[cx, cy]
    re = float(np.mean(v[inside, 0]) * np.median(th[thick]) / NU) if inside.any() else float("nan")
    return {"x_front": xn, "x_back": up, "y_half": ym,
            "x_front_outer": float(x[:, 0].max() + 0.5 * r0), "x_back_outer": float(x[:, 0].min() - 0.5 * r0),
            "y_half_outer": float(np.abs(x[:, 1]).max() + 0.5 * r0),
            "h_max": float(th.max()), "h_mean": float(occ.mean()) if occ.size else float("nan"), "reynolds": re,
            "speed_max": float(np.sqrt((v ** 2).sum(axis=1)).max()),
            "volume": x.shape[0] * r0 ** 3}


KEYS = ("x_front", "x_back", "y_half", "x_front_outer", "x_back_outer", "y_half_outer", "h_max", "h_mean",
        "reynolds", "volume", "speed_max")


def run_level(level, quick=False, backend="cpu"):
    r0, dt = level["r0"], level["dt"]
    t_end = level.get("t_end", _t_end(quick))
    s = Solver(sc.loads(scene_text(r0, dt, t_end, level.get("tau")), {"solver.backend": backend}))
    times = sample_times(quick)
    times = times[times <= t_end + 1e-9]
    out = {k: np.full(times.size, np.nan) for k in KEYS}
    t0 = time.perf_counter()
    k = 0
    while k < times.size:
        if s.t >= times[k] - 1e-9:
            f = s.fluid_host(["x", "v"])
            for key, val in measure(f["x"], f["v"], r0).items():
                out[key][k] = val
            k += 1
            continue
        s.step()
    wall = time.perf_counter() - t0
    d = s.diag
    out.update({"wall": wall, "steps": s.step_count, "n_fluid": s.n_fluid, "n_boundary": s.n_boundary,
                "clamped": s.n_clamped_total, "iterations": float(np.mean(d["iterations"])),
                "cg_iterations": float(np.mean(d["cg_iterations"])), "dt_mean": float(np.mean(d["dt"]))})
    return out


def run(quick=False, backend="cpu") -> xr.Dataset:
    return assemble([run_level(lv, quick, backend) for lv in levels(quick)], quick, backend)


def axisymmetric_half_width(t):
    """The early limit [m]: where BM-A's similarity profile is H_STAR (xi* r_N), r_N = 0.715 L (t /
    T)^(1/2) (validation/huppert_bm_a.py, in Lister's scales)."""
    en = bma.similarity_profile()[0]
    return bma.xi_star() * en * L_S * np.sqrt(np.asarray(t, float) / T_S)


def _nrmse(model, data):
    """(NRMSE = RMSE / (max - min of data), relative RMS error) over the finite pairs."""
    ok = np.isfinite(data) & np.isfinite(model)
    e = model[ok] - data[ok]
    return float(np.sqrt(np.mean(e ** 2)) / (data[ok].max() - data[ok].min())), \
        float(np.sqrt(np.mean((e / data[ok]) ** 2)))


def assemble(results, quick=False, backend="cpu") -> xr.Dataset:
    """The report from the results of ``levels(quick)``, in that order."""
    lvs = levels(quick)
    t = sample_times(quick)
    tt = t / T_S
    runs = [lv["name"] for lv in lvs]
    st = {}
    for k in KEYS:  # a run shorter than the case (dt / 2) is padded with nan
        a = np.full((len(results), t.size), np.nan)
        for i, r in enumerate(results):
            a[i, :len(r[k])] = r[k]
        st[k] = a
    d = data_scaled()
    inside = d[:, 0] <= _t_end(quick) / T_S + 1e-9
    d = d[inside]
    at = np.array([int(np.argmin(np.abs(tt - td))) for td in d[:, 0]])  # the samples at the outlines
    xs, ys, us = (st[k][:, at] / L_S for k in ("x_front", "y_half", "x_back"))
    fx = [_nrmse(x, d[:, 1]) for x in xs]
    fy = [_nrmse(y, d[:, 3]) for y in ys]
    up = d[:, 2]
    fu = [_nrmse(u, up) if np.isfinite(up).sum() >= 2 else (np.nan, np.nan) for u in us]
    nx, rx = np.array(fx).T
    ny, ry = np.array(fy).T
    common = np.all(np.isfinite(xs[:len(_res(quick))]), axis=0)  # the outlines every resolution reaches
    nx3 = np.array([_nrmse(x[common], d[common, 1])[0] for x in xs])
    ny3 = np.array([_nrmse(y[common], d[common, 3])[0] for y in ys])
    nu_, ru = np.array(fu).T
    late = (tt >= LATE[0] - 1e-9) & (tt <= LATE[1] + 1e-9)
    data_expo = float(np.log(d[3, 1] / d[2, 1]) / np.log(d[3, 0] / d[2, 0])) if len(d) >= 4 else float("nan")

    def expo(f):  # only a run that covers the whole span
        ok = late & np.isfinite(f)
        if not (np.isfinite(f[tt >= LATE[1] - 1e-9]).any() and ok.sum() >= 3):
            return float("nan")
        return float(np.polyfit(np.log(t[ok]), np.log(f[ok]), 1)[0])
    late_expo = np.array([expo(f) for f in st["x_front"]])
    late_expo_y = np.array([expo(f) for f in st["y_half"]])
    data_expo_y = float(np.log(d[3, 3] / d[2, 3]) / np.log(d[3, 0] / d[2, 0])) if len(d) >= 4 else float("nan")
    us_outer = st["x_back_outer"][:, at] / L_S
    early = (tt >= EARLY[0] - 1e-9) & (tt <= EARLY[1] + 1e-9)
    y_axi = axisymmetric_half_width(t)
    early_ratio = np.nanmean(st["y_half"][:, early] / y_axi[early], axis=1)
    win = tt >= EARLY[0] - 1e-9
    vol_err = st["volume"] / (Q * t) - 1.0
    layer = np.array([len(disc_template(VENT_RADIUS, lv["r0"], (0.0, 0.0, 1.0))) * lv["r0"] ** 3 for lv in lvs])
    vol_err_max = np.nanmax(np.abs(vol_err[:, win]), axis=1)
    vol_tol_t = np.maximum(0.01, (1 + OWED_MAX) * layer[:, None] / (Q * t[None, :]))  # per sample
    vol_margin = np.nanmax(np.abs(vol_err[:, win]) / vol_tol_t[:, win], axis=1)  # <= 1 asked
    re = np.nanmax(st["reynolds"][:, win], axis=1)
    aspect_t = st["h_mean"] / st["y_half"]
    aspect = np.nanmax(aspect_t[:, win], axis=1)
    aspect_at = aspect_t[:, at]
    reduced_re = np.nanmax((aspect_t * st["reynolds"])[:, win], axis=1)
    across_thick = np.nanmin(st["h_max"][:, win], axis=1) / np.array([lv["r0"] for lv in lvs])
    across = np.nanmin(st["h_mean"][:, win], axis=1) / np.array([lv["r0"] for lv in lvs])
    clamped = np.array([r["clamped"] for r in results])
    splash = np.array([np.nanmax(st["speed_max"][i, win]) / vent_speed(lv["r0"]) for i, lv in enumerate(lvs)])
    finest = len(_res(quick)) - 1
    pairs = [] if quick else [(i, len(_res(quick)) + k) for k, (i, _) in enumerate(DT_PAIRS)]

    def change(i, j):
        """x_N of run j against run i over the samples both reach from 0.4 T: (RMS of the relative change,
        its mean, RMS change of the power law fitted to each) and the relative change per sample (nan
        where either is missing)."""
        both = np.isfinite(st["x_front"][j]) & np.isfinite(st["x_front"][i]) & win
        rel = (st["x_front"][j] - st["x_front"][i]) / st["x_front"][i]
        fit = [np.exp(np.polyval(np.polyfit(np.log(t[both]), np.log(f[both]), 1), np.log(t[both])))
               for f in (st["x_front"][i], st["x_front"][j])]
        return (float(np.sqrt(np.mean(rel[both] ** 2))), float(np.mean(rel[both])),
                float(np.sqrt(np.mean(((fit[1] - fit[0]) / fit[0]) ** 2))), np.where(both, rel, np.nan))
    dt_change, dt_bias, dt_change_fit = (np.full(len(pairs), np.nan) for _ in range(3))
    dt_rel = np.full((len(pairs), t.size), np.nan)
    for k, (i, j) in enumerate(pairs):
        dt_change[k], dt_bias[k], dt_change_fit[k], dt_rel[k] = change(i, j)
    split = tt <= DT_SPLIT + 1e-9
    dt_bias_early = np.array([np.nanmean(np.where(split, r, np.nan)) if np.isfinite(r[split]).any() else np.nan
                              for r in dt_rel])
    dt_bias_late = np.array([np.nanmean(np.where(~split, r, np.nan)) if np.isfinite(r[~split]).any() else np.nan
                             for r in dt_rel])
    ctrl_change = ctrl_bias = ctrl_fit = q_change = q_bias = q_fit = float("nan")
    ctrl_rel = q_rel = np.full(t.size, np.nan)
    if not quick:  # the judged pair's dt / 2 run against its dt / 4 run, and the control against the base run
        q_change, q_bias, q_fit, q_rel = change(pairs[0][1], len(lvs) - 2)
        ctrl_change, ctrl_bias, ctrl_fit, ctrl_rel = change(DT_PAIRS[0][0], len(lvs) - 1)
    regime = bool(np.all(clamped == 0) and np.all(re < RE_MAX) and np.all(reduced_re < 0.05))
    vol_ok = bool(np.all(vol_margin <= 1.0))
    if quick:
        ok = bool(rx[finest] < QUICK_X and ry[finest] < QUICK_Y and vol_ok and regime)
    else:
        ok = bool(nx[finest] < NRMSE_GOOD and ny[finest] < NRMSE_GOOD and nx[LONG] < NRMSE_GOOD
                  and ny[LONG] < NRMSE_GOOD and abs(late_expo[LONG] - data_expo) <= 0.05
                  and abs(early_ratio[finest] - 1.0) < 0.1 and across_thick[finest] >= 6 and bool(np.all(np.abs(dt_bias) < DT_TOL))
                  and vol_ok and regime)
    u = {"units": "m"}
    ds = xr.Dataset(
        {"x_front": (("run", "time"), st["x_front"], {**u, "long_name": f"downslope front x_N: outline at h = {H_STAR} H"}),
         "y_half": (("run", "time"), st["y_half"], {**u, "long_name": f"largest half-width y_max: outline at h = {H_STAR} H"}),
         "x_back": (("run", "time"), st["x_back"], {**u, "long_name": f"upslope extent: outline at h = {H_STAR} H"}),
         "x_front_outer": (("run", "time"), st["x_front_outer"], {**u, "long_name": "largest x of a particle + r0/2"}),
         "y_half_outer": (("run", "time"), st["y_half_outer"], {**u, "long_name": "largest |y| of a particle + r0/2"}),
         "x_back_outer": (("run", "time"), st["x_back_outer"], {**u, "long_name": "smallest x of a particle - r0/2"}),
         "thickness_max": (("run", "time"), st["h_max"], {**u, "long_name": "thickest 2 r0 column (volume / area)"}),
         "reynolds_t": (("run", "time"), st["reynolds"], {"units": "1", "long_name": "mean downslope speed x median thickness / nu (columns > 0.5 H)"}),
         "volume": (("run", "time"), st["volume"], {"units": "m3", "long_name": "fluid particles x r0^3"}),
         "volume_error": (("run", "time"), vol_err, {"units": "1", "long_name": "volume / (Q t) - 1"}),
         "half_width_axisymmetric": ("time", y_axi, {**u, "long_name": "xi* 0.715 L (t / T)^(1/2): the early (axisymmetric) limit at h = 0.3 H"}),
         "data_t": ("outline", d[:, 0], {"units": "1", "long_name": "Lister 1992 outline time / T (experiment's T = 38.1 s)"}),
         "data_x_front": ("outline", d[:, 1], {"units": "1", "long_name": "Lister 1992 downslope front / L"}),
         "data_x_back": ("outline", d[:, 2], {"units": "1", "long_name": "Lister 1992 upslope extent / L (nan: not given)"}),
         "data_y_half": ("outline", d[:, 3], {"units": "1", "long_name": "Lister 1992 max half-width / L"}),
         "model_x_front": (("run", "outline"), xs, {"units": "1", "long_name": "x_N / L at the outline times"}),
         "model_y_half": (("run", "outline"), ys, {"units": "1", "long_name": "y_max / L at the outline times"}),
         "model_x_back": (("run", "outline"), us, {"units": "1", "long_name": "upslope extent / L at the outline times"}),
         "nrmse_x_front": ("run", nx, {"units": "1", "long_name": "NRMSE of x_N against the outlines (RMSE / data range)"}),
         "nrmse_y_half": ("run", ny, {"units": "1", "long_name": "NRMSE of y_max against the outlines"}),
         "nrmse_x_front_common": ("run", nx3, {"units": "1", "long_name": "NRMSE of x_N over the outlines every resolution reaches (a dt/2 run: those of them it reaches)"}),
         "nrmse_y_half_common": ("run", ny3, {"units": "1", "long_name": "NRMSE of y_max over the outlines every resolution reaches (a dt/2 run: those of them it reaches)"}),
         "speed_max_ratio": ("run", splash, {"units": "1", "long_name": "largest particle speed from 0.4 T / the vent's jet speed (splashes)"}),
         "t_end": ("run", [lv.get("t_end", _t_end(quick)) for lv in lvs], {"units": "s"}),
         "nrmse_x_back": ("run", nu_, {"units": "1", "long_name": "NRMSE of the upslope extent (two outlines)"}),
         "relative_rms_x_front": ("run", rx, {"units": "1", "long_name": "RMS of (x_N - data) / data over the outlines"}),
         "relative_rms_y_half": ("run", ry, {"units": "1", "long_name": "RMS of (y_max - data) / data over the outlines"}),
         "relative_rms_x_back": ("run", ru, {"units": "1", "long_name": "RMS relative error of the upslope extent"}),
         "late_exponent": ("run", late_expo, {"units": "1", "long_name": f"log-log slope of x_N over t / T in [{LATE[0]}, {LATE[1]}]"}),
         "late_exponent_y": ("run", late_expo_y, {"units": "1", "long_name": "the same for y_max (1/3 in the limit t >> T)"}),
         "data_late_exponent": ((), data_expo, {"units": "1", "long_name": "Lister's x_N exponent between the third and fourth outlines"}),
         "early_half_width_ratio": ("run", early_ratio, {"units": "1", "long_name": f"mean y_max / axisymmetric law over t / T in [{EARLY[0]}, {EARLY[1]}]"}),
         "volume_error_max": ("run", vol_err_max, {"units": "1", "long_name": "largest |volume / (Q t) - 1| from 0.4 T"}),
         "volume_tolerance": (("run", "time"), vol_tol_t, {"units": "1", "long_name": "1 % or 1 + OWED_MAX vent layers / (Q t), whichever is larger"}),
         "volume_margin": ("run", vol_margin, {"units": "1", "long_name": "largest |volume error| / its tolerance from 0.4 T (<= 1 asked)"}),
         "reynolds": ("run", re, {"units": "1", "long_name": "largest Re from 0.4 T"}),
         "aspect_at_outlines": (("run", "outline"), aspect_at, {"units": "1", "long_name": "mean thickness inside the outline / y_max at the outline times"}),
         "reduced_reynolds": ("run", reduced_re, {"units": "1", "long_name": "largest aspect x Re from 0.4 T (thin-film inertia)"}),
         "particles_across_thickest": ("run", across_thick, {"units": "1", "long_name": "fewest particles across the thickest column from 0.4 T"}),
         "model_x_back_outer": (("run", "outline"), us_outer, {"units": "1", "long_name": "outermost particle upslope / L at the outline times"}),
         "data_late_exponent_y": ((), data_expo_y, {"units": "1", "long_name": "Lister's y_max exponent between the third and fourth outlines"}),
         "dt_halving_bias": ("dt_pair", dt_bias, {"units": "1", "long_name": "mean of (x_N(dt/2) - x_N(dt)) / x_N(dt) over the same samples from 0.4 T (judged: |.| < 1 %)"}),
         "dt_halving_bias_early": ("dt_pair", dt_bias_early, {"units": "1", "long_name": f"dt_halving_bias over the samples from 0.4 to {DT_SPLIT:g} T"}),
         "dt_halving_bias_late": ("dt_pair", dt_bias_late, {"units": "1", "long_name": f"dt_halving_bias over the samples after {DT_SPLIT:g} T"}),
         "dt_halving_relative": (("dt_pair", "time"), dt_rel, {"units": "1", "long_name": "(x_N(dt/2) - x_N(dt)) / x_N(dt) per sample from 0.4 T"}),
         "dt_quarter_change": ((), q_change, {"units": "1", "long_name": "RMS of (x_N(dt/4) - x_N(dt/2)) / x_N(dt/2) at l / 3 from 0.4 T: what the RMS measure gives between two runs of the same resolution that differ only in dt (nan in quick mode)"}),
         "dt_quarter_bias": ((), q_bias, {"units": "1", "long_name": "mean of (x_N(dt/4) - x_N(dt/2)) / x_N(dt/2), same samples"}),
         "dt_quarter_change_fit": ((), q_fit, {"units": "1", "long_name": "RMS change of the power law fitted to x_N from 0.4 T at dt / 4 against dt / 2"}),
         "dt_quarter_relative": ("time", q_rel, {"units": "1", "long_name": "(x_N(dt/4) - x_N(dt/2)) / x_N(dt/2) per sample from 0.4 T"}),
         "dt_control_relative": ("time", ctrl_rel, {"units": "1", "long_name": f"(x_N({CONTROL:g} dt) - x_N(dt)) / x_N(dt) per sample from 0.4 T"}),
         "dt_halving_change_fit": ("dt_pair", dt_change_fit, {"units": "1", "long_name": "RMS change of the power law fitted to x_N from 0.4 T at dt / 2"}),
         "aspect_ratio": ("run", aspect, {"units": "1", "long_name": "largest mean thickness inside the outline / y_max from 0.4 T"}),
         "particles_across": ("run", across, {"units": "1", "long_name": "fewest particles across the mean thickness inside the outline, from 0.4 T"}),
         "thickness_mean": (("run", "time"), st["h_mean"], {**u, "long_name": "mean thickness of the columns inside the outline"}),
         "dt_control_change": ((), ctrl_change, {"units": "1", "long_name": f"RMS of (x_N({CONTROL:g} dt) - x_N(dt)) / x_N(dt) at l / 3, same samples: the floor of the dt / 2 measure (nan in quick mode)"}),
         "dt_control_bias": ((), ctrl_bias, {"units": "1", "long_name": f"mean of (x_N({CONTROL:g} dt) - x_N(dt)) / x_N(dt), same samples"}),
         "dt_control_change_fit": ((), ctrl_fit, {"units": "1", "long_name": f"RMS change of the power law fitted to x_N from 0.4 T at {CONTROL:g} dt"}),
         "dt_halving_change": ("dt_pair", dt_change, {"units": "1", "long_name": "RMS of (x_N(dt/2) - x_N(dt)) / x_N(dt) from 0.4 T to the dt/2 run's end (reported; its mean, dt_halving_bias, is judged)"}),
         "r0": ("run", [lv["r0"] for lv in lvs], {"units": "m"}),
         "dt_max": ("run", [lv["dt"] for lv in lvs], {"units": "s"}),
         "dt_mean": ("run", [r["dt_mean"] for r in results], {"units": "s"}),
         "steps": ("run", [r["steps"] for r in results], {"units": "1"}),
         "particles_clamped": ("run", clamped, {"units": "1", "long_name": "particle-steps held at the domain's box (0 asked)"}),
         "n_fluid": ("run", [r["n_fluid"] for r in results], {"units": "1"}),
         "n_boundary": ("run", [r["n_boundary"] for r in results], {"units": "1"}),
         "pressure_iterations": ("run", [r["iterations"] for r in results], {"units": "1", "long_name": "mean PCISPH iterations per step"}),
         "cg_iterations": ("run", [r["cg_iterations"] for r in results], {"units": "1", "long_name": "mean implicit-viscosity CG iterations per step"}),
         "wall_time": ("run", [r["wall"] for r in results], {"units": "s", "long_name": "wall time of the run (stepping and sampling)"}),
         "L": ((), L_S, {**u, "long_name": "Lister's length L = (3 nu Q / (g sin tan^3))^(1/4) of the runs"}),
         "T": ((), T_S, {"units": "s", "long_name": "Lister's time T = L^3 tan / Q of the runs"}),
         "H": ((), H_S, {**u, "long_name": "Lister's thickness H = L tan of the runs"}),
         "L_experiment": ((), L_EXP, u), "T_experiment": ((), T_EXP, {"units": "s"}),
         "slope": ((), math.degrees(THETA), {"units": "degree", "long_name": "slope of the runs (experiment: 2.5)"}),
         "flux": ((), Q, {"units": "m3 s-1", "long_name": "vent volume rate (scaled; Lister: 1.48e-6)"}),
         "length_scale": ((), ELL, {**u, "long_name": "l = (3 nu Q / g)^(1/4)"}),
         "time_scale": ((), TAU, {"units": "s", "long_name": "tau = l^3 / Q"}),
         "nu": ((), NU, {"units": "m2 s-1"}), "gravity": ((), G, {"units": "m s-2"}),
         "vent_radius": ((), VENT_RADIUS, u)},
        coords={"run": runs, "time": ("time", t, {"units": "s"}),
                "dt_pair": ("dt_pair", [runs[i] for i, _ in pairs], {"long_name": "the run repeated at dt / 2"})},
        attrs={"case": CASE,
               "reference": "Lister 1992 (JFM 242) silicone oil on a 2.5 degree slope, six outlines (as in "
                            "../shared/LAVA_BENCHMARKS.md), in Lister's similarity variables; early limit: the "
                            "axisymmetric constant-flux law (Huppert 1982)",
               "criterion": (f"quick: x_N within {100 * QUICK_X:.0f} % and y_max within {100 * QUICK_Y:.0f} % (RMS) of the first two outlines" if quick else
                             "NRMSE of x_N and of y_max against the outlines each run reaches < 10 % (Dietterich "
                             "et al. 2017 good fit) at the finest resolution (three outlines) and the long run "
                             "(four), the long run's late x_N exponent within 0.05 of the data's, early half-width "
                             "at the finest within 10 % of the axisymmetric law and >= 6 particles across its thickest "
                             "column; x_N changes < 1 % at dt / 2 on average from 0.4 T (the mean relative change, at l / 3 and "
                             "l / 4; the coarsest at dt / 4 and at 0.99 dt reported)")
                            + "; volume within 1 % (or 3 vent layers) of Q t; every run: no particle clamped, Re < 0.3, "
                            "aspect x Re < 0.05",
               "setup": f"scaled BM-C: theta {math.degrees(THETA):g} degrees (experiment 2.5, compared in Lister's "
                        f"variables), rho {RHO} kg/m^3, nu {NU} m^2/s, Q {Q:.4g} m^3/s (Lister 1.48e-6), L {L_S:.4g} m, "
                        f"T {T_S:.4g} s, to {_t_end(quick) / T_S:g} T; vent radius l/2 in a no-slip plane, tilted "
                        "gravity, implicit viscosity with incremental pressure coupling",
               "nrmse_good": NRMSE_GOOD, "nrmse_best_dietterich": NRMSE_BEST,
               "passed": int(ok), "backend": backend, "quick": int(quick)})
    return ds


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import log_ticks, title
    fig, ax = plt.subplots(1, 5, figsize=(20, 3.8))
    L, T = float(ds.L), float(ds["T"])
    t = ds.time.values / T
    ax[0].loglog(ds.data_t.values, ds.data_x_front.values, "ks", ms=6, label="Lister 1992: x_N")
    ax[0].loglog(ds.data_t.values, ds.data_y_half.values, "k^", ms=6, label="Lister 1992: y_max")
    ax[0].loglog(t, ds.half_width_axisymmetric.values / L, "k:", lw=1, label="axisymmetric law")
    for i, r in enumerate(ds.run.values):
        ax[0].loglog(t, ds.x_front.sel(run=r).values / L, "-", lw=1, color=f"C{i}", label=f"{r}: x_N")
        ax[0].loglog(t, ds.y_half.sel(run=r).values / L, "--", lw=1, color=f"C{i}")
    ax[0].set_xlabel("t / T"); ax[0].set_ylabel("x_N / L (solid), y_max / L (dashed)"); ax[0].legend(fontsize=6)
    res = [r for r in ds.run.values if " dt" not in str(r)]
    r0 = ds.r0.sel(run=res).values
    ax[1].loglog(r0, ds.nrmse_x_front_common.sel(run=res).values * 100, "o-", color="C0", label="x_N (outlines 1-3)")
    ax[1].loglog(r0, ds.nrmse_y_half_common.sel(run=res).values * 100, "s-", color="C1", label="y_max (outlines 1-3)")
    longest = [r for r in res if float(ds.t_end.sel(run=r)) == float(ds.t_end.max())]
    if len(longest) < len(res):  # the long run over every outline it reaches
        ax[1].loglog(ds.r0.sel(run=longest).values, ds.nrmse_x_front.sel(run=longest).values * 100, "o",
                     mfc="none", ms=10, color="C0", label=f"x_N, {longest[0]} (all)")
        ax[1].loglog(ds.r0.sel(run=longest).values, ds.nrmse_y_half.sel(run=longest).values * 100, "s",
                     mfc="none", ms=10, color="C1", label=f"y_max, {longest[0]} (all)")
    ax[1].axhline(100 * ds.attrs["nrmse_good"], color="C3", ls=":", label="10 % (good fit)")
    ax[1].axhline(100 * ds.attrs["nrmse_best_dietterich"], color="C2", ls=":", label="3.69 % (best code)")
    ax[1].set_ylim(1.0, 40.0)
    ax[1].set_xlabel("r0 [m]"); ax[1].set_ylabel("NRMSE against the outlines [%]"); ax[1].legend(fontsize=6, ncol=2, loc="upper left")
    ax[2].loglog(r0, ds.wall_time.sel(run=res).values, "o-")
    for r in res:
        ax[2].annotate(f"to {float(ds.t_end.sel(run=r)) / T:.1f} T", (float(ds.r0.sel(run=r)),
                       float(ds.wall_time.sel(run=r))), fontsize=7, textcoords="offset points", xytext=(4, 4))
    ax[2].set_xlabel("r0 [m]"); ax[2].set_ylabel("wall time of the run [s]")
    for i, r in enumerate(res):
        ax[3].plot(ds.data_t.values, ds.model_x_front.sel(run=r).values / ds.data_x_front.values - 1, "o-",
                   color=f"C{i}", label=f"{r}: x_N")
        ax[3].plot(ds.data_t.values, ds.model_y_half.sel(run=r).values / ds.data_y_half.values - 1, "^--",
                   color=f"C{i}")
    ax[3].axhline(0, color="k", lw=0.5)
    ax[3].set_xlabel("t / T (outlines)"); ax[3].set_ylabel("ours / Lister - 1 (o x_N, ^ y_max)"); ax[3].legend(fontsize=7)
    if "dt_halving_relative" in ds and ds.sizes.get("dt_pair", 0):  # the dt study, sample by sample
        series = [(f"{p}: dt/2 vs dt", ds.dt_halving_relative.isel(dt_pair=k).values, float(ds.dt_halving_bias.isel(dt_pair=k)))
                  for k, p in enumerate(ds.dt_pair.values)]
        series += [(f"{ds.dt_pair.values[0]}: dt/4 vs dt/2", ds.dt_quarter_relative.values, float(ds.dt_quarter_bias)),
                   (f"{ds.dt_pair.values[0]}: {CONTROL:g} dt vs dt", ds.dt_control_relative.values, float(ds.dt_control_bias))]
        for i, (lab, rel, mean) in enumerate(series):
            ax[4].plot(t, 100 * rel, "-", lw=1, color=f"C{i}", label=f"{lab} (mean {100 * mean:+.2f} %)")
            ax[4].axhline(100 * mean, color=f"C{i}", ls="--", lw=0.8)
        ax[4].axhspan(-100 * DT_TOL, 100 * DT_TOL, color="0.9", zorder=0, label=f"mean within {100 * DT_TOL:.0f} % asked")
        ax[4].set_xlabel("t / T"); ax[4].set_ylabel("x_N change [%]"); ax[4].legend(fontsize=6)
    else:
        ax[4].set_axis_off()
    for a in ax[:3]:
        log_ticks(a)
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    res = [r for r in ds.run.values if " dt" not in str(r)]
    cells = ", ".join(f"{100 * float(ds.nrmse_x_front.sel(run=r)):.1f} / {100 * float(ds.nrmse_y_half.sel(run=r)):.1f} % "
                      f"({str(r)[3:]}, {int(np.isfinite(ds.model_x_front.sel(run=r).values).sum())} outlines, "
                      f"{float(ds.wall_time.sel(run=r)):.0f} s)" for r in res)
    f = res[-1]
    long_run = str(ds.run.values[int(np.nanargmax(ds.late_exponent.values))]) if np.isfinite(ds.late_exponent.values).any() else f
    return (f"x_N / y_max NRMSE against Lister's outlines {cells} vs Dietterich's 10 % good fit / 3.69 % best; "
            f"late x_N exponent {float(ds.late_exponent.sel(run=long_run)):.3f} (data {float(ds.data_late_exponent):.3f}, "
            f"7/9 in the limit), y_max {float(ds.late_exponent_y.sel(run=long_run)):.3f} (data "
            f"{float(ds.data_late_exponent_y):.3f}); early half-width {float(ds.early_half_width_ratio.sel(run=f)):.3f} x "
            f"the axisymmetric law; upslope extent {100 * float(ds.relative_rms_x_back.sel(run=f)):.0f} % (RMS) short "
            f"of the data at h = 0.3 H, the outermost particle "
            f"{100 * float(np.sqrt(np.nanmean((ds.model_x_back_outer.sel(run=f).values / ds.data_x_back.values - 1) ** 2))):.0f} %; "
            + ("" if ds.sizes.get("dt_pair", 0) == 0 else
               "dt/2 changes x_N on average by " + ", ".join(
                   f"{100 * float(ds.dt_halving_bias.isel(dt_pair=k)):+.2f} % (RMS "
                   f"{100 * float(ds.dt_halving_change.isel(dt_pair=k)):.2f} %, fitted law "
                   f"{100 * float(ds.dt_halving_change_fit.isel(dt_pair=k)):.2f} %) at {str(p)[3:]}"
                   + f" (judged, within {100 * DT_TOL:.0f} % asked"
                   + (f"; over 0.4-{DT_SPLIT:g} / {DT_SPLIT:g}-{SHORT_END:g} T alone "
                      f"{100 * float(ds.dt_halving_bias_early.isel(dt_pair=k)):+.2f} / "
                      f"{100 * float(ds.dt_halving_bias_late.isel(dt_pair=k)):+.2f} %, reported"
                      + (", the start-up's above 1 %: a miss" if abs(float(ds.dt_halving_bias_early.isel(dt_pair=k))) > DT_TOL else "")
                      if "dt_halving_bias_early" in ds else "")
                   + ")"
                   for k, p in enumerate(ds.dt_pair.values))
               + ("" if not np.isfinite(float(ds.get("dt_quarter_bias", np.nan))) else
                  f"; dt/4 against dt/2 at {str(ds.dt_pair.values[0])[3:]}: {100 * float(ds.dt_quarter_bias):+.2f} % "
                  f"on average (RMS {100 * float(ds.dt_quarter_change):.2f} %)")
               + ("" if not np.isfinite(float(ds.get("dt_control_change", np.nan))) else
                  f"; a {100 * (1 - CONTROL):.0f} % smaller dt alone changes it by {100 * float(ds.dt_control_change):.2f} % "
                  f"(RMS; mean {100 * float(ds.dt_control_bias):+.2f} %, fitted law "
                  f"{100 * float(ds.get('dt_control_change_fit', np.nan)):.2f} %) at {str(ds.dt_pair.values[0])[3:]} "
                  "(one control run: how much this measure moves when nearly nothing changes)") + "; ")
            + f"volume within {100 * float(ds.volume_error_max.max()):.2f} % of Q t; Re <= {float(ds.reynolds.max()):.3f}, "
            f"aspect {' / '.join(f'{v:.2f}' for v in ds.aspect_at_outlines.sel(run=long_run).values)} at the "
            f"outlines (slope {float(ds.slope):g} degrees, the experiment 2.5), aspect x Re <= "
            f"{float(ds.reduced_reynolds.max()):.3f}; particles across the thickest column / the mean thickness >= "
            f"{float(ds.particles_across_thickest.sel(run=f)):.1f} / {float(ds.particles_across.sel(run=f)):.1f} (6 asked)")
