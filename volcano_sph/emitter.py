"""Eruption vents: lava injected at a temperature, speed and rate on a schedule of intermittent
eruptions (the paper's Eruption scene, Fig 8).

A vent is a disc of radius R [m] at ``position`` facing ``direction``. While an eruption is on,
lava leaves the disc at ``speed`` [m/s]: the volume rate is pi R^2 speed [m^3/s] (give ``rate``
instead of ``radius`` and R = sqrt(rate / (pi speed))). Particles are injected as layers: a disc
of the cubic lattice (spacing r0) every time the lava has moved r0 through the vent plane, placed
where that layer would be now (the travelled distance beyond r0 is kept, so the spacing along the
jet is exactly r0 at any dt). Eruption k (k = 0 .. count-1) is on for start + k period <= t <
start + k period + duration [s].

Inflow zone and blocked vent: while a vent erupts, every lava particle within r0 ahead of the
vent plane (inside the disc) moves at the jet velocity, so the vent pushes the lava in front of it
(a vent under a pool of earlier lava keeps erupting). The zone is a prescribed motion, a piston
(``InflowPiston``): its particles start the step at the jet velocity (drive_i), and inside the pressure
solve every prediction puts them at x + dt w moving at w (piston_i, PCISPH's after_predict; again after
the effects that correct the prediction, shifting and collision), so the pressure makes room ahead of
the jet within the step. Before, the zone only started the step at jet speed and the step's viscosity
and pressure then slowed it by an amount that depends on dt: under BM-C's viscous dome (l / 3, dt =
0.08 sqrt(r0 / g), to 3.3 T) the vent was blocked in 1164 / 1033 / 246 steps at dt / (dt / 2) / (dt / 4)
(29 / 13 / 1.5 % of them), so most layers came in through the column lift below at dt and few at dt / 4,
and halving dt moved the current's front by -1.9 % on average (validation/lister_bm_c.py). With the
piston: 216 / 244 / 265 blocked steps (~45-50 lifts at each dt), and dt / 2 moved the front by -0.5 %
(measured with this module at 9668795 + the piston). The piston is on while the vent's last layer found room (a vent that waits
is not pushed into what blocks it) and off in a scene with ``[effects.phase]``: there a piston would
drive lava into a solid seal that does not give way (the zone then only starts the step at jet speed,
as before; not measured with the piston). A layer is injected only when no lava
particle lies closer than 0.75 r0 to the new layer's plane inside the disc (the previous layer has
moved on);
otherwise the vent waits, so a vent sealed by solid lava (frozen particles ignore the push) never
stacks particles onto each other, which would explode the pressure solve.

Submerged vent: after 5 steps without room the vent lifts the lava column above it by one layer
(``shift_column_i``) and injects the layer. The travel that blocked steps drop (a blocked layer waits
as one owed layer; the travel beyond it) is kept as ``debt``, at most ``OWED_MAX`` layers, so a vent
sealed by solid lava saves up little; after a layer is injected, a debt of a layer or more is paid
back by one more lift and layer (at most one per step, each lift making exactly one layer of room:
no layer is squeezed in closer than r0 behind the last, and a breaking seal gives no burst). A vent
thus keeps its volume rate within 1 + OWED_MAX layers (validation/huppert_bm_a.py measures the
delivered volume against rate x time; tests/test_emitter.py). Any blocked jet accrues debt: a jet
blocked for a step now and then owes a fraction of a layer and, once it owes a whole one, pays it
with a lift even if it is not under a pool (the lift then moves its own column ahead by r0).
Before the debt, the 5 waiting steps of every layer were lost: a vent under a pool of viscous lava,
whose jet the viscosity stops in one step, delivered ~70 % of its rate (measured in BM-A's set-up).
The debt ends with its eruption.

Emission runs on the device: the disc template is uploaded once; a step writes the new rows in
place (x = centre + template, v = speed * direction, the other fields set to their start values).
"""
from __future__ import annotations

import math

import numpy as np
from .stages import Stage

#: most layers' travel a blocked vent owes [1] (volcano_sph/solver.py ``_emit``)
OWED_MAX = 2


def in_slab_i(i, x, c0, c1, c2, d0, d1, d2, R2, half, out):
    """out[i] = 1 when particle i lies within ``half`` [m] of the vent plane and inside radius^2 R2."""
    r0_ = x[i, 0] - c0
    r1_ = x[i, 1] - c1
    r2_ = x[i, 2] - c2
    a = r0_ * d0 + r1_ * d1 + r2_ * d2
    q = r0_ * r0_ + r1_ * r1_ + r2_ * r2_ - a * a
    out[i] = 1 if (a > -half and a < half and q < R2) else 0


def drive_i(i, x, v, c0, c1, c2, d0, d1, d2, R2, a_lo, a_hi, w0, w1, w2):
    """Inflow zone: a particle between a_lo and a_hi [m] along the jet from the vent plane, inside
    radius^2 R2, moves at the jet velocity w [m/s]."""
    r0_ = x[i, 0] - c0
    r1_ = x[i, 1] - c1
    r2_ = x[i, 2] - c2
    a = r0_ * d0 + r1_ * d1 + r2_ * d2
    q = r0_ * r0_ + r1_ * r1_ + r2_ * r2_ - a * a
    if a > a_lo and a < a_hi and q < R2:
        v[i, 0] = w0
        v[i, 1] = w1
        v[i, 2] = w2


def piston_i(i, x, x_pred, v_pred, c0, c1, c2, d0, d1, d2, R2, a_lo, a_hi, w0, w1, w2, dt):
    """Inflow zone inside the pressure solve: a particle of drive_i's zone (by its position x at the
    start of the step) is predicted at x + dt w moving at w [m/s], whatever the pressure does to it, so
    the prediction's density (and the pressure that makes room ahead) sees the jet's motion."""
    r0_ = x[i, 0] - c0
    r1_ = x[i, 1] - c1
    r2_ = x[i, 2] - c2
    a = r0_ * d0 + r1_ * d1 + r2_ * d2
    q = r0_ * r0_ + r1_ * r1_ + r2_ * r2_ - a * a
    if a > a_lo and a < a_hi and q < R2:
        x_pred[i, 0] = x[i, 0] + dt * w0
        x_pred[i, 1] = x[i, 1] + dt * w1
        x_pred[i, 2] = x[i, 2] + dt * w2
        v_pred[i, 0] = w0
        v_pred[i, 1] = w1
        v_pred[i, 2] = w2


def shift_column_i(i, x, c0, c1, c2, d0, d1, d2, R_in, R_out, a_min, step, phase, use_phase):
    """Submerged vent: lava particle i in the column over the vent (from a_min [m] to 21 steps along
    the jet from the new layer's plane) moves ``step`` [m] along the jet inside radius R_in [m],
    tapering linearly to 0 at R_out [m] (a sharp column edge would land lifted particles on their
    unlifted neighbours) and beyond one step along the jet; this makes room for the new layer.
    Solid lava stays (it seals the vent). The fade keeps lava far ahead (e.g. against a crater
    wall) from being pushed into the rock; over 5 steps it raised the peak compression of
    cases/stress_remelt.toml to 19 %, over 20 steps it stays below 10 %."""
    if use_phase != 0:
        if phase[i] != 0:
            return
    r0_ = x[i, 0] - c0
    r1_ = x[i, 1] - c1
    r2_ = x[i, 2] - c2
    a = r0_ * d0 + r1_ * d1 + r2_ * d2
    q = r0_ * r0_ + r1_ * r1_ + r2_ * r2_ - a * a
    if a >= a_min and a < 21.0 * step and q < R_out * R_out:
        rho_ = math.sqrt(q) if q > 0.0 else 0.0
        w = 1.0 if rho_ <= R_in else (R_out - rho_) / (R_out - R_in)
        if a > step:  # along the jet the lift fades out over 20 steps: a local 5 % compression that the
            w *= (21.0 * step - a) / (20.0 * step)  # pressure solve removes, and nothing far ahead moves
        x[i, 0] += w * step * d0
        x[i, 1] += w * step * d1
        x[i, 2] += w * step * d2


class InflowPiston:
    """The vents' inflow zones as a prescribed motion inside the pressure solve (module docstring): an
    ``after_predict`` hook of the PCISPH loop, applied once more to the corrected prediction."""

    def __init__(self, solver):
        self.solver = solver

    def after_predict(self, ctx):
        sv = self.solver
        for v in sv.vents:
            if v.blocked_run == 0 and v.on(sv.t):
                ctx.backend.piston(ctx.f["x"], ctx.s["x_pred"], ctx.s["v_pred"], np.asarray(v.e.position, float),
                                   v.dir, v.radius + 0.5 * sv.r0, -0.5 * sv.r0, sv.r0, v.e.speed * v.dir,
                                   ctx.dt_next)


def disc_template(radius, r0, direction):
    """Lattice points [m] of spacing r0 within ``radius`` of the centre, in the plane normal to
    ``direction`` (at least the centre point)."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    a = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(d, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    m = int(math.ceil(radius / r0)) + 1
    g = np.arange(-m, m + 1) * r0
    U, V = np.meshgrid(g, g, indexing="ij")
    keep = U ** 2 + V ** 2 <= radius ** 2 + 1e-12
    pts = U[keep][:, None] * e1 + V[keep][:, None] * e2
    if len(pts) == 0:
        pts = np.zeros((1, 3))
    return np.ascontiguousarray(pts)


class Vent:
    """One ``[[emitter]]`` of a scene (module docstring); ``travel`` and ``debt`` [m] are its state."""

    def __init__(self, e, r0, backend):
        self.e = e
        self.r0 = r0
        d = np.asarray(e.direction, float)
        self.dir = d / np.linalg.norm(d)
        self.radius = math.sqrt(e.rate / (math.pi * e.speed)) if e.rate > 0 else e.radius
        self.template_host = disc_template(self.radius, r0, self.dir)
        self.template = backend.asarray(self.template_host)
        self.travel = 0.0
        self.was_on = False
        self.n_emitted = 0
        self.n_blocked = 0
        self.blocked_run = 0  # consecutive blocked attempts
        self.debt = 0.0  # travel [m] lost in blocked steps, paid back by a submerged vent

    @property
    def volume_rate(self):
        """Volume rate while erupting [m^3/s] (of the lattice disc: template size * r0^3 * speed / r0)."""
        return len(self.template_host) * self.r0 ** 2 * self.e.speed

    def on(self, t):
        e = self.e
        if t < e.start:
            return False
        k = int((t - e.start) // e.period) if e.period > 0 else 0
        if e.count > 0 and k >= e.count:
            return False
        return (t - e.start - k * e.period) < e.duration

    def layers_due(self, t, dt):
        """Advance the vent by dt [s] at time t [s]; returns the offsets [m] (along the jet) of the
        layers to inject now."""
        if not self.on(t):
            self.travel = 0.0
            self.debt = 0.0  # an eruption's debt ends with it (the next one starts owing nothing)
            self.was_on = False
            return []
        if not self.was_on:  # an eruption starts: its first layer leaves now
            self.was_on = True
            self.travel = self.r0
        else:
            self.travel += self.e.speed * dt
        out = []
        while self.travel >= self.r0 and len(out) < 8:
            self.travel -= self.r0
            out.append(self.travel)
        return out


#: the per-particle stages of this module (volcano_sph/stages.py generates their launchers)
STAGES = (Stage(in_slab_i, over="x"), Stage(drive_i, over="x"), Stage(piston_i, over="x"), Stage(shift_column_i, over="x"))
