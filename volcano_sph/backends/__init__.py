"""Backend selection, in one place: ``get_backend("cpu" | "cuda" | "auto", kernel=...)``."""



class BackendError(RuntimeError):
    """The requested backend cannot run here."""


def cuda_available() -> bool:
    """True when numba-cuda sees a GPU (or the simulator is enabled)."""
    try:
        from numba import cuda
        return bool(cuda.is_available())
    except Exception:  # numba-cuda missing or broken driver: no CUDA
        return False


def get_backend(name: str = "cpu", kernel: str = "cubic_spline"):
    """Return a backend object. "auto" picks CUDA when a GPU (or NUMBA_ENABLE_CUDASIM=1) is there."""
    if name == "auto":
        name = "cuda" if cuda_available() else "cpu"
    if name == "cpu":
        from .cpu import CPUBackend
        return CPUBackend(kernel)
    if name == "cuda":
        if not cuda_available():
            raise BackendError("backend 'cuda': no CUDA device found (set NUMBA_ENABLE_CUDASIM=1 for the "
                               "simulator, or use backend = \"cpu\")")
        from .cuda import CUDABackend
        return CUDABackend(kernel)
    raise BackendError(f"backend: unknown value {name!r}; allowed: cpu, cuda, auto")


__all__ = ["get_backend", "cuda_available", "BackendError"]
