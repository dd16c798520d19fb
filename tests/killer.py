"""Run the tdem command line and SIGKILL it at a chosen point (a driver for test_reliability.py).

    python tests/killer.py POINT ARGS...

POINT is ``step:N`` (right after the N-th event of this process) or ``write:NAME:N`` (during the
N-th atomic write of a file called NAME by this process: half of its bytes are in the temporary
file, the rename never happens). ARGS are tdem's (``run SCENE -o OUT ...``).
"""
from __future__ import annotations

import os
import signal
import sys
import tempfile
from pathlib import Path


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def _kill_after_step(n: int) -> None:
    from tdem import prediction
    original, count = prediction.Predictor.step, [0]

    def step(self):
        ev = original(self)
        count[0] += 1
        if count[0] == n:
            _die()
        return ev
    prediction.Predictor.step = step


def _kill_in_write(name: str, n: int) -> None:
    from tdem import io
    original, count = io.atomic_write, [0]

    def atomic_write(path, data):
        path = Path(path)
        if path.name == name:
            count[0] += 1
            if count[0] == n:
                path.parent.mkdir(parents=True, exist_ok=True)
                fd, _ = tempfile.mkstemp(dir=path.parent, prefix="." + path.name + ".")
                raw = data.encode() if isinstance(data, str) else data
                os.write(fd, raw[: len(raw) // 2])
                os.fsync(fd)
                _die()
        return original(path, data)
    io.atomic_write = atomic_write


def main() -> int:
    point, args = sys.argv[1], sys.argv[2:]
    kind, *rest = point.split(":")
    if kind == "step":
        _kill_after_step(int(rest[0]))
    else:
        _kill_in_write(rest[0], int(rest[1]))
    from tdem.cli import main as tdem_main
    return tdem_main(args)


if __name__ == "__main__":
    sys.exit(main())
