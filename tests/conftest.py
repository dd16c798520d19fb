"""Shared test set-up: Taichi runs once per session, on the CPU, in float64.

This file and tdem/cli.py are the only places that call ``ti.init``.
"""
import taichi as ti

import pytest


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu_f64():
    """Initialise Taichi once: CPU backend, float64 default, errors only in the log."""
    ti.init(arch=ti.cpu, default_fp=ti.f64, log_level=ti.ERROR)
    yield
