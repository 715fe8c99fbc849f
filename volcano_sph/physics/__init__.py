"""Physics written once: per-particle functions with every input as an argument.

Each module is named after the published method it implements. Functions here are plain Python;
``volcano_sph.backends`` compiles them for the CPU (numba.njit) and for CUDA (cuda.jit device
functions). They never import numba.cuda.
"""
