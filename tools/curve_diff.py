"""Compare two trees of scene outputs (``tools/check_identical.py --keep DIR``, run by two code
versions): per scene, whether the events and their beams are the same, and the largest relative
difference of the load factor, displacement and force columns of curve.csv.

    python tools/curve_diff.py OLD_DIR NEW_DIR      # a markdown table; exit 1 if events differ

Relative difference of a column: max_k |new_k - old_k| / |old_k| over the rows with old_k != 0.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from tdem.io import read_curve, read_npz

COLUMNS = ("load_factor", "displacement", "force")


def rel_diff(old: np.ndarray, new: np.ndarray) -> float:
    nz = old != 0
    return float(np.max(np.abs(new[nz] - old[nz]) / np.abs(old[nz]), initial=0.0))


def broken_same(old: Path, new: Path) -> str:
    """Whether the final beam states of the two checkpoints agree ('-' without checkpoints)."""
    a, b = old / "checkpoint.npz", new / "checkpoint.npz"
    if not (a.is_file() and b.is_file()):
        return "-"
    return "yes" if np.array_equal(read_npz(a)["beam_state"], read_npz(b)["beam_state"]) else "**no**"


def scene_row(name: str, old: Path, new: Path) -> tuple[str, bool]:
    co, cn = read_curve(old / "curve.csv"), read_curve(new / "curve.csv")
    same = co.shape == cn.shape and np.array_equal(co[:, [0, 4]], cn[:, [0, 4]])
    diffs = [rel_diff(co[:, k], cn[:, k]) if same else float("nan") for k in (1, 2, 3)]
    cells = [name, str(len(co)), "yes" if same else "**no**", broken_same(old, new)]
    cells += [f"{d:.1e}" for d in diffs]
    return "| " + " | ".join(cells) + " |", same


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("old", type=Path)
    p.add_argument("new", type=Path)
    args = p.parse_args()
    print("| scene | events | same events and beams | same broken beams | "
          + " | ".join(f"max rel. diff {c}" for c in COLUMNS) + " |")
    print("|---|---:|---|---|" + "---:|" * len(COLUMNS))
    ok = True
    for old in sorted(d for d in args.old.iterdir() if (d / "curve.csv").is_file()):
        row, same = scene_row(old.name, old, args.new / old.name)
        ok &= same
        print(row)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
