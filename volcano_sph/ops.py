"""Element-wise array operations the solver launches on either backend (fills and copies).

Plain per-index functions, declared as stages (volcano_sph/stages.py) like the physics."""
from .stages import Stage


def fill_vec_i(i, a, g0: float, g1: float, g2: float):
    """a[i] = (g0, g1, g2)."""
    a[i, 0] = g0
    a[i, 1] = g1
    a[i, 2] = g2


def fill_scalar_i(i, a, c: float):
    """a[i] = c."""
    a[i] = c


def copy_vec_i(i, src, dst):
    """dst[i, :] = src[i, :]."""
    for d in range(dst.shape[1]):
        dst[i, d] = src[i, d]


STAGES = (Stage(fill_vec_i, over="a"), Stage(fill_scalar_i, over="a"), Stage(copy_vec_i, over="dst"))
