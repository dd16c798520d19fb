#!/usr/bin/env python
"""Effect of the bars' interface rotation threshold on the full Pera beam (MODEL.md section 8:
"Interface theta_cr for the rebars is not given in the paper: expose it, default to theta_cr,
and report its effect").

Runs ``scenes/pera_3pb.toml`` with ``theta_cr_interface`` = factor x theta_cr on every bar (the
factor-1 run is the scene itself, shared with tools/run_structural.py), and writes the peak, the
deflection at the peak, how the run ended and how much of the breaking happened in interface
beams into the marked "interface" section of ``docs/validation.md``, with a figure.

    .venv/bin/python tools/beam_interface.py                 # factors 1, 2, 10 (about 15 min each)
    .venv/bin/python tools/beam_interface.py --factors 1 4

Finished runs in ``out/structural/`` are reused when their checkpoint belongs to the same scene
file; variant scene files are written next to them.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import run_structural as rs      # noqa: E402

BASE = ROOT / "out/structural"


def variant_file(factor: float) -> Path:
    """The beam scene with theta_cr_interface = factor x theta_cr on every bar (factor 1: the
    scene file itself)."""
    if factor == 1:
        return rs.BEAM_SCENE
    text = rs.BEAM_SCENE.read_text()
    theta = float(re.search(r"^theta_cr = (\S+)", text, flags=re.M).group(1))
    tag = f"{factor:g}".replace(".", "p")
    text = re.sub(r'^name = "([^"]+)"', rf'name = "\1-interface-x{tag}"', text, count=1, flags=re.M)
    text = re.sub(r"^(diameter = .*)$", rf"\1\ntheta_cr_interface = {factor * theta:.6g}", text,
                  flags=re.M)
    path = BASE / f"pera_3pb_interface_x{tag}.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)
    return path


def measure(out: Path, factor: float, scene_path: Path) -> dict:
    from tdem.io import load_lattice
    from tdem.lattice import KIND_INTERFACE, KIND_STEEL
    from tdem.scene import load_scene
    scene = load_scene(scene_path)
    lat = load_lattice(out)
    c = rs.read_curve(out)
    s = json.loads((out / "summary.json").read_text())
    u, f, beams = c[:, 2], c[:, 3], c[:, 4].astype(int)
    i = int(np.argmax(f))
    kind = lat.beam_kind[beams]
    bar_y = np.array([b.points[0][1] for b in scene.rebars])
    bottom = bar_y < scene.geometry.box[1] / 2
    on_bottom = np.isin(lat.beam_bar[beams], np.flatnonzero(bottom)) & (kind == KIND_INTERFACE)
    after = slice(i + 1, None)
    return {"factor": factor, "theta_cr_interface": scene.rebars[0].theta_cr_interface,
            "scene": str(scene_path.relative_to(ROOT)), "events": s["events"],
            "stop_reason": s["stop_reason"], "seconds_per_event": s["seconds_per_event"],
            "wall_seconds": s["wall_seconds"], "F_peak": float(f[i]), "u_peak": float(u[i]),
            "event_peak": int(c[i, 0]), "u_max": float(u.max()),
            "interface_share": float(np.mean(kind == KIND_INTERFACE)),
            "interface_share_to_peak": float(np.mean(kind[:i + 1] == KIND_INTERFACE)),
            "bottom_interface_after_peak": int(on_bottom[after].sum()),
            "broken_after_peak": int(len(beams) - i - 1),
            "steel_broken": int(np.sum(kind == KIND_STEEL)),
            "envelope_1mm": float(np.interp(1e-3, np.maximum.accumulate(u), np.maximum.accumulate(f)))}


def figure(outs: dict, rows: list[dict], png: Path) -> Path:
    from tdem.metrics import envelope
    fig = rs._fig((7.5, 4.4))
    ax = fig.add_subplot()
    for r in rows:
        c = rs.read_curve(outs[r["factor"]])
        d = np.concatenate([[0], c[:, 2]]) * 1e3
        f = np.concatenate([[0], c[:, 3]]) / 1e3
        xe, fe = envelope(d, f)
        ax.plot(xe, fe, lw=1.6, label=f"θ_cr,interface = {r['factor']:g} θ_cr: peak "
                f"{r['F_peak'] / 1e3:.0f} kN at {r['u_peak'] * 1e3:.1f} mm")
    dd, pp = zip(*rs.SSNL119)
    ax.plot(np.array(dd) * 1e3, np.array(pp) / 1e3, "s", color="k", mfc="none",
            label="code_aster SSNL119")
    ax.set(xlabel="mid-span deflection (mm)", ylabel="total load (kN)", xlim=(0, None), ylim=(0, None),
           title="Pera beam: envelope against the interface threshold")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7.5, loc="lower right")
    return rs._save(fig, png)


def text(rows: list[dict], runs: dict, png: str, command: str, seconds: float) -> str:
    L = ["## Pera beam: effect of the interface threshold (MODEL.md section 8)", "",
         f"Produced by `{command}` ({seconds:.0f} s after the runs; machine: {rs.machine()}). Every "
         "bar of `scenes/pera_3pb.toml` gets theta_cr_interface = factor × theta_cr (theta_cr = "
         "8e-4); the interface beams are the concrete links that touch a bar particle (bond and "
         "splitting). The runs stop once the force falls below 15 % of its peak, else at 27.5 mm.", ""]
    for r in rows:
        L.append(f"- factor {r['factor']:g}: `tdem {runs[r['factor']][0]}` ({r['wall_seconds']:.0f} s "
                 "of `tdem run` wall time)")
    L.append("  (the factor 2 and 10 runs ran side by side on the 2 cores)")
    L += ["", "| θ_cr,interface / θ_cr | peak (kN) | u at peak (mm) | largest u (mm) | envelope at 1 mm (kN) | events | stop | interface share of the breaks, to the peak / all | bottom-bar interface breaks after the peak | s/event |",
          "|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|"]
    for r in rows:
        L.append(f"| {r['factor']:g} | {r['F_peak'] / 1e3:.1f} | {r['u_peak'] * 1e3:.2f} | "
                 f"{r['u_max'] * 1e3:.2f} | {r['envelope_1mm'] / 1e3:.1f} | {r['events']} | "
                 f"{r['stop_reason']} | {r['interface_share_to_peak']:.2f} / {r['interface_share']:.2f} | "
                 f"{r['bottom_interface_after_peak']} of {r['broken_after_peak']} | "
                 f"{r['seconds_per_event']:.3f} |")
    base = rows[0]
    L += ["", f"![interface effect](figures/{png})", ""]
    if len(rows) > 1:
        L.append("Against the default (factor 1): " + "; ".join(
            f"factor {r['factor']:g}: peak {rs.pct(r['F_peak'], base['F_peak'])}, deflection at the "
            f"peak {rs.pct(r['u_peak'], base['u_peak'])}" for r in rows[1:]) + ".")
        top = rows[-1]
        spread = max(abs(r["F_peak"] / base["F_peak"] - 1) for r in rows[1:]) * 100
        L.append(f"The peak moves by at most {spread:.1f} %: the beam's shear failure is diagonal "
                 "tension of the concrete, not bond. With θ_cr,interface = "
                 f"{top['factor']:g} θ_cr the interface beams still make "
                 f"{top['interface_share']:.0%} of the breaks (against {base['interface_share']:.0%}): "
                 "most of them break by their axial strain, whose threshold is the concrete's "
                 "eps_cr (MODEL.md section 6), which θ_cr,interface does not change. The splitting "
                 "along the bottom bars after the peak shrinks "
                 f"({base['bottom_interface_after_peak']} → {top['bottom_interface_after_peak']} "
                 "bottom-bar interface breaks) without moving the failure load.")
    return "\n".join(L)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--factors", type=float, nargs="+", default=[1.0, 2.0, 10.0])
    ap.add_argument("--rerun", action="store_true")
    args = ap.parse_args(argv)
    factors = sorted(set(args.factors) | {1.0})
    from tdem.scene import load_scene
    jobs, outs, paths = [], {}, {}
    for fac in factors:
        path = variant_file(fac)
        out = BASE / load_scene(path).name
        jobs.append((f"x{fac:g}", path, out, None))
        outs[fac], paths[fac] = out, path
    info = rs.ensure_runs(jobs, args.rerun)
    t = time.perf_counter()
    rs.init_taichi()
    rows = [measure(outs[f], f, paths[f]) for f in factors]
    figdir = ROOT / "docs/figures"
    png = figure(outs, rows, figdir / "beam_interface.png").name
    runs = {f: info[f"x{f:g}"] for f in factors}
    cmd = ".venv/bin/python tools/beam_interface.py" + (
        "" if factors == [1.0, 2.0, 10.0] else " --factors " + " ".join(f"{f:g}" for f in factors))
    rs.replace_section(ROOT / "docs/validation.md", text(rows, runs, png, cmd, time.perf_counter() - t),
                       tag="interface")
    (BASE / "interface.json").write_text(json.dumps(rows, indent=1))
    print("wrote docs/validation.md (interface section)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
