"""Small scenes for tests (seconds on 2 cores, and small enough for the CUDA simulator)."""
from volcano_sph import scene as sc

TINY_DAM = """
name = "tiny_dam"
[domain]
lower = [-0.15, -0.15, -0.15]
upper = [0.65, 0.35, 0.6]
[solver]
particle_spacing = 0.05
max_density_error = 0.01
dt_max = 0.004
end_time = 0.1
output_interval = 0.02
[material]
viscosity = 0.001
[effects.viscosity]
model = "morris1997"
wall = "free_slip"
[[fluid]]
lower = [0.0, 0.0, 0.0]
upper = [0.2, 0.2, 0.3]
[[boundary]]
type = "box"
lower = [0.0, 0.0, 0.0]
upper = [0.5, 0.2, 0.45]
layers = 2
"""

# closed-bottom tank at rest (hydrostatic tests and the validation case)
TANK = """
name = "tank"
[domain]
lower = [-0.1, -0.1, -0.1]
upper = [0.3, 0.3, 0.5]
[solver]
particle_spacing = 0.025
max_density_error = 0.005
dt_max = 0.002
end_time = 1.0
[material]
viscosity = 0.01
boundary_viscosity = 0.01
[effects.viscosity]
model = "morris1997"
wall = "no_slip"
[[fluid]]
lower = [0.0, 0.0, 0.0]
upper = [0.2, 0.2, 0.3]
[[boundary]]
type = "box"
lower = [0.0, 0.0, 0.0]
upper = [0.2, 0.2, 0.4]
layers = 2
"""


def tiny_dam(**overrides):
    return sc.loads(TINY_DAM, overrides)


def tiny_hot_dam(**overrides):
    """The tiny dam break with heat transfer: 1400 K water-like fluid on 300 K walls, conductivities
    large enough (50 and 20 W/m/K) that temperatures change visibly within a few steps."""
    ov = {"effects.conduction": {"boundary_conductivity": 20.0}, "material.conductivity": 50.0}
    ov.update(overrides)
    sc_ = sc.loads(TINY_DAM, ov)
    sc_.fluid[0].temperature = 1400.0
    return sc_


def tiny_lava(**overrides):
    """The tiny hot dam as basaltic lava: Seeton viscosity (Fuji 1707 basalt preset) on 1450 K lava
    over 300 K walls, so mu rises as the lava loses heat to the walls."""
    ov = {"material.rest_density": 2700.0,
          "effects.viscosity": {"model": "seeton2006", "preset": "basalt_fuji1707", "mu_max": 1e5,
                                "wall": "no_slip"}}
    ov.update(overrides)
    sc_ = tiny_hot_dam(**ov)
    sc_.fluid[0].temperature = 1450.0
    return sc_


def tank_with_phase(k=0.0, **overrides):
    """The closed tank with heat and state transition; k = 0 keeps every temperature where a test
    puts it (T_solidify 1350 K, T_melt 1400 K)."""
    ov = {"effects.conduction": {"boundary_conductivity": k}, "material.conductivity": k,
          "effects.phase": {"T_solidify": 1350.0, "T_melt": 1400.0, "k_solid": k, "k_liquid": k}}
    ov.update(overrides)
    sc_ = sc.loads(TANK, ov)
    sc_.fluid[0].temperature = 1450.0
    return sc_


VENT = """
[[emitter]]
position = [0.3, 0.1, 0.25]
direction = [0.0, 0.0, 1.0]
radius = 0.06
speed = 1.0
duration = 0.1
"""


def tiny_vent(**overrides):
    """The tiny dam with a vent above the floor erupting at once (1 m/s, 5-particle disc)."""
    return sc.loads(TINY_DAM + VENT, overrides)


# a layer of hot fluid on a floor, periodic in x and y (period 4h x 3h), flowing along x; jittered so
# that pressure acts, with particles on the seams from the start
TINY_PERIODIC = """
name = "tiny_periodic"
[domain]
lower = [0.0, 0.0, -0.15]
upper = [0.4, 0.3, 0.45]
periodic = [true, true, false]
[solver]
particle_spacing = 0.05
max_density_error = 0.01
dt_max = 0.004
end_time = 0.1
jitter = 0.15
[material]
viscosity = 0.001
boundary_viscosity = 0.001
conductivity = 50.0
[effects.viscosity]
model = "morris1997"
wall = "no_slip"
[effects.conduction]
boundary_conductivity = 20.0
[[fluid]]
lower = [0.0, 0.0, 0.0]
upper = [0.4, 0.3, 0.2]
velocity = [1.0, 0.4, 0.0]
temperature = 1400.0
[[boundary]]
type = "plane"
point = [0.2, 0.15, 0.0]
normal = [0.0, 0.0, 1.0]
size = [0.3, 0.4]
"""


def tiny_periodic(**overrides):
    return sc.loads(TINY_PERIODIC, overrides)


def coverage_scenes():
    """Scene variants that together launch every stage of the stage table (volcano_sph/stages.py)
    and every hand-written CUDA kernel: tests/test_cuda.py (PTX) and tests/test_stages.py
    (simulator replay) assert that none is missed."""
    phase = {"effects.phase": {"T_solidify": 1449.99, "T_melt": 1460.0}}  # near-wall lava solidifies in step 1
    contact = {"effects.collision": {"epsilon": 0.9}, "effects.friction": {"coefficient": 0.3}}
    smoke = {"effects.smoke": {"T_smoke": 1300.0, "rate": 50.0, "vorticity": 0.5}}
    implicit = {"effects.viscosity": {"model": "seeton2006", "preset": "basalt_fuji1707", "integration": "implicit",
                                      "wall": "no_slip"}, **phase}
    return [tiny_dam(), tiny_dam(**{"solver.warm_start": True, "solver.local_delta": True}),
            tiny_dam(**{"solver.kernel": "wendland_c2"}), tiny_hot_dam(), tiny_lava(), tiny_lava(**phase),
            tiny_lava(**implicit), tiny_hot_dam(**{"effects.cooling": {"h_conv": 20.0}}),
            tiny_dam(**contact), tiny_lava(**phase, **contact), tiny_vent(),
            tiny_vent(**phase, **{"effects.conduction": {}}),  # with phase the inflow piston is off: drive_i alone sets the zone's velocity
            tiny_lava(**phase, **{"fluid[0].velocity": [0.3, 0.0, -0.2]}),  # moving lava freezes: x* != x
            tiny_hot_dam(**smoke, **contact),
            tiny_hot_dam(**{"effects.smoke": {**smoke["effects.smoke"], "lifetime": 0.001}}),  # smoke dies in step 2
            tiny_dam(**{"effects.xsph": {"epsilon": 0.05}}), tiny_dam(**{"effects.damping": {"rate": 2.0}}), tiny_dam(**{"effects.shifting": {}}),
            tiny_hot_dam(**{"effects.conduction": {"boundary_conductivity": 20.0, "active_set": False}}),
            tiny_periodic(**contact)]
