"""The process's start-up: Taichi in float64 on the CPU or a GPU, and numpy's and scipy's own
BLAS limited to one thread. The command line, the sweep's workers and the Python API
(``tdem.run``, through ``ensure_taichi``) call it; nothing else in the library calls ``ti.init``."""
from __future__ import annotations

import contextlib
import io
import logging
import os

from .errors import TdemError

log = logging.getLogger(__name__)


# numpy's and scipy's wheels each bundle an OpenBLAS (libscipy_openblas64_, libscipy_openblas);
# CHOLMOD links the system's (libopenblas).
WHEEL_BLAS = "libscipy_openblas"


def limit_wheel_blas() -> None:
    """numpy's and scipy's OpenBLAS to one thread; CHOLMOD's keeps its threads.

    Each OpenBLAS keeps its own pool, and its idle threads spin for a while after a call. tdem's
    numpy work is small (element matrices, 6 x 6 eigenproblems), but the threads it wakes then
    spin beside CHOLMOD's during a factorization: on 2 cores the first factorization of a 2D
    lattice of 3,249 particles took 0.10 s instead of 0.025 s (docs/performance.md,
    "Threads")."""
    import scipy.linalg  # noqa: F401 - loads scipy's OpenBLAS, so that it is limited too
    from threadpoolctl import ThreadpoolController
    ThreadpoolController().select(prefix=WHEEL_BLAS).limit(limits=1)


def init_taichi(arch: str) -> None:
    """ti.init in float64 on the requested backend (a missing GPU is a user error), after
    ``limit_wheel_blas``.

    ``gpu`` tries CUDA, then Vulkan (Taichi falls back to the CPU silently when neither has a
    device; its generic ``ti.gpu`` also probes OpenGL, which crashes on machines without one).

    Taichi's banner (its version at import, the arch at ``ti.init``) goes to the log at INFO,
    not to stdout, which holds tdem's JSON.
    """
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
    import taichi as ti  # imported before stdout is redirected (Taichi checks it)
    limit_wheel_blas()
    if arch == "gpu":
        for backend in (ti.cuda, ti.vulkan):
            _quiet_init(ti, backend)
            if ti.lang.impl.current_cfg().arch == backend:
                return
        raise TdemError("command line", "--arch", "no CUDA or Vulkan device found", "gpu")
    _quiet_init(ti, ti.cpu)


def _quiet_init(ti, backend) -> None:
    banner = io.StringIO()
    with contextlib.redirect_stdout(banner):
        ti.init(arch=backend, default_fp=ti.f64, log_level=ti.ERROR)
    log.info("taichi %s: %s", ".".join(map(str, ti.__version__)), banner.getvalue().strip())


def taichi_started() -> bool:
    """Whether this process has initialised Taichi (``ti.init``), without importing it."""
    import sys
    ti = sys.modules.get("taichi")
    return ti is not None and ti.lang.impl.get_runtime().prog is not None


def ensure_taichi(arch: str = "cpu") -> None:
    """``init_taichi(arch)`` unless Taichi is running already (then its arch stays): the
    Python API's start-up on first use."""
    if not taichi_started():
        init_taichi(arch)
