"""Taichi's start-up: float64 on the CPU or a GPU. The command line and the sweep's workers call
it; nothing else in the library calls ``ti.init``."""
from __future__ import annotations

from .errors import TdemError


def init_taichi(arch: str) -> None:
    """ti.init in float64 on the requested backend; a missing GPU is a user error.

    ``gpu`` tries CUDA, then Vulkan (Taichi falls back to the CPU silently when neither has a
    device; its generic ``ti.gpu`` also probes OpenGL, which crashes on machines without one).
    """
    import taichi as ti
    if arch == "gpu":
        for backend in (ti.cuda, ti.vulkan):
            ti.init(arch=backend, default_fp=ti.f64, log_level=ti.ERROR)
            if ti.lang.impl.current_cfg().arch == backend:
                return
        raise TdemError("command line", "--arch", "no CUDA or Vulkan device found", "gpu")
    ti.init(arch=ti.cpu, default_fp=ti.f64, log_level=ti.ERROR)
