"""Shared test set-up: Taichi runs once per session, on the CPU, in float64, started as the
command line starts it (tdem.backend.init_taichi, which also limits numpy's and scipy's BLAS to
one thread)."""
import pytest

from tdem.backend import init_taichi


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu_f64():
    """Initialise Taichi once: CPU backend, float64 default, errors only in the log."""
    init_taichi("cpu")
    yield
