"""The pictures of docs/outputs.md, from runs of shipped scenes: the default beam's curve, a
strength test's stress-strain curve, the reduced Pera beam's 3D crack views and (with chromium)
screenshots of a report page and of the interactive 3D view.

    .venv/bin/python tools/dev/output_figures.py          # about 10 s on 2 shared cores

Writes docs/figures/outputs_*.png; the runs go to a temporary folder.
"""
from __future__ import annotations

import argparse
import dataclasses
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

from tdem.backend import init_taichi  # noqa: E402
from tdem.report_page import write_report  # noqa: E402
from tdem.run import run_scene  # noqa: E402
from tdem.scene import load_scene  # noqa: E402

FIGURES = ROOT / "docs" / "figures"
RUNS = {"default": ROOT / "tdem" / "scenes" / "default.toml",
        "tension": ROOT / "scenes" / "material_tension_2d.toml",
        "pera": ROOT / "scenes" / "pera_3pb_small.toml"}


def run(name: str, tmp: Path) -> Path:
    """The scene ``name`` of RUNS, with its pictures, into tmp/name."""
    scene = load_scene(RUNS[name])
    scene = dataclasses.replace(scene, output=dataclasses.replace(scene.output, render=True, vtu=False))
    run_scene(scene, tmp / name)
    return tmp / name


def screenshot(url: str, png: Path, size: str, budget_ms: int) -> bool:
    """A headless chromium screenshot of ``url``; False where chromium is missing."""
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        print("chromium not found: no screenshots", file=sys.stderr)
        return False
    subprocess.run([exe, "--headless", "--disable-gpu", "--no-sandbox", "--hide-scrollbars",
                    f"--virtual-time-budget={budget_ms}", f"--screenshot={png}", f"--window-size={size}", url],
                   capture_output=True, check=True, timeout=120)
    return True


def main() -> int:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    init_taichi("cpu")
    FIGURES.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        outs = {name: run(name, Path(tmp)) for name in RUNS}
        copies = {"outputs_curve.png": outs["default"] / "renders" / "curve.png",
                  "outputs_stress_strain.png": outs["tension"] / "renders" / "curve.png",
                  "outputs_cracks_3d.png": outs["pera"] / "renders" / "cracks_final.png"}
        for name, src in copies.items():
            shutil.copyfile(src, FIGURES / name)
        page = write_report(outs["default"])
        screenshot(page.as_uri(), FIGURES / "outputs_report.png", "1000,1400", 2000)
        screenshot((outs["pera"] / "renders" / "cracks_3d.html").as_uri(), FIGURES / "outputs_interactive.png",
                   "1100,760", 6000)
    print("wrote", ", ".join(sorted(p.name for p in FIGURES.glob("outputs_*.png"))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
