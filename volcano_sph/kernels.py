"""SPH smoothing kernels in 3D, written once as plain functions.

Both backends compile these leaves (``numba.njit`` on the CPU, ``numba.cuda.jit(device=True)``
on the GPU) and pass the compiled kernel into the per-particle functions as an argument, so the
kernel is chosen by name in the scene and specialised at compile time.

Conventions (all SI):
- ``h`` is the *support radius* in m (the paper's h): W(r) = 0 for r >= h.
- ``w(r, h)`` returns W in 1/m^3.
- ``f(r, h)`` returns the gradient factor F = (dW/dr) / r in 1/m^5, so that
  grad_i W(x_ij) = F(|x_ij|) * x_ij. F is finite at r = 0 for both kernels.
"""
import math

PI = math.pi


def cubic_w(r, h):
    """Cubic B-spline (Monaghan 1992) with compact support h [m]; returns W [1/m^3]."""
    q = r / h
    k = 8.0 / (PI * h * h * h)
    if q <= 0.5:
        return k * (6.0 * q * q * q - 6.0 * q * q + 1.0)
    if q <= 1.0:
        t = 1.0 - q
        return k * 2.0 * t * t * t
    return 0.0


def cubic_f(r, h):
    """Gradient factor (dW/dr)/r [1/m^5] of the cubic spline; grad W = F * x_ij."""
    q = r / h
    l = 48.0 / (PI * h * h * h)
    if q <= 0.5:
        # dW/dr = l/h * q (3q - 2); dividing by r = q h removes the singular-looking q
        return l / (h * h) * (3.0 * q - 2.0)
    if q <= 1.0:
        t = 1.0 - q
        return -l * t * t / (h * r)
    return 0.0


def wendland_w(r, h):
    """Wendland C2 kernel (Wendland 1995; Dehnen & Aly 2012 normalisation in 3D), support h [m]."""
    q = r / h
    if q >= 1.0:
        return 0.0
    s = 21.0 / (2.0 * PI * h * h * h)
    t = 1.0 - q
    return s * t * t * t * t * (1.0 + 4.0 * q)


def wendland_f(r, h):
    """Gradient factor (dW/dr)/r [1/m^5] of Wendland C2: dW/dq = -20 s q (1-q)^3."""
    q = r / h
    if q >= 1.0:
        return 0.0
    s = 21.0 / (2.0 * PI * h * h * h)
    t = 1.0 - q
    return -20.0 * s * t * t * t / (h * h)


#: name in the scene -> (W, F) plain functions
KERNELS = {
    "cubic_spline": (cubic_w, cubic_f),
    "wendland_c2": (wendland_w, wendland_f),
}
