"""The laws of the event loop, each one module registered once.

A law declares the scene switch that builds it (``wanted``), its per-beam state (arrays it adds
to the event state), the next critical load factor of its beams under the current unit solution
(``candidate``: exact, since every event is a linear step) and the low-rank change of the factor
its step makes (``take``), each step logged with one of its own op codes so that a checkpoint
replays it bitwise (``replay``). The event loop (tdem.prediction.Predictor) asks every law of a
scene for its candidate and takes the first; it knows no law by name.

Adding a law: a module with a ``Law`` subclass decorated by ``@register``, and its import in the
list at the bottom of this file.
"""
from __future__ import annotations

from .base import (CORE_OPS, OP_BREAK, OP_PIN, OP_REFACTOR, REGISTRY, Law, arg_limits, op_codes,  # noqa: F401
                   register, unregister, wanted_laws)
from . import sawtooth, strain, steel, contact  # noqa: E402,F401,I001  - the shipped laws register themselves, in this order
