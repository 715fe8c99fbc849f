"""volcano-sph: SPH volcano eruptions after Zhang et al. 2017 (CAVW, e1758), on Numba CPU and CUDA."""
__version__ = "0.1.0"
