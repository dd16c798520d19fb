"""Figures of the speed-against-error study (tdem.studies.knobs): errors against cost per knob."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .knobs import DEFAULT_TOL, DELTAS


def _fig(w, h):
    """A Figure of w x h inches at 110 dpi with its own Agg canvas."""
    fig = Figure(figsize=(w, h), dpi=110)
    FigureCanvasAgg(fig)
    return fig


FLOOR = 1e-4      # errors (%) below this are drawn at it on log axes


def fig_density(R: dict, figdir: Path) -> Path:
    """Errors of the lattice densities against the wall time per run."""
    den = R["density"]
    fig = _fig(10, 7)
    labels = {"E": "E_x (homogenized)", "nu": "nu_x (homogenized)", "peak": "peak load",
              "work": "work of fracture (to 10 % of the peak)"}
    for i, k in enumerate(("E", "nu", "peak", "work")):
        ax = fig.add_subplot(2, 2, i + 1)
        per = [r for r in den["per_n"] if r["n"] != den["ref_n"]]
        w = [r["wall"] for r in per]
        e = [100 * r[f"{k}_err"] for r in per]
        sd = [100 * r[f"{k}_sd"] for r in per]
        ax.errorbar(w, e, yerr=sd, fmt="o-", capsize=3, label="seed mean (bars: seed s.d.)")
        for r, x, y in zip(per, w, e):
            ax.annotate(f"{r['n']}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
        for row in den["rows"]:
            if row["n"] != den["ref_n"]:
                ax.plot(row["wall"], 100 * (row[k] - den["ref"][k]) / den["ref"][k], ".", color="0.6", ms=3)
        ax.axhspan(-1, 1, color="g", alpha=0.08, label="+-1 %")
        band = 100 * den["ref_sd"][k]
        ax.axhspan(-band, band, color="0.5", alpha=0.15, label=f"reference seed s.d. ({band:.2g} %)")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xscale("log")
        ax.set_xlabel("wall time per run (s)")
        ax.set_ylabel("error vs reference (%)")
        ax.set_title(labels[k], fontsize=9)
        if i == 0:
            ax.legend(fontsize=6)
    fig.suptitle(f"Lattice density: plate 0.2 x 0.1 m, cells (2n, n) (labels: n), "
                 f"reference n = {den['ref_n']}", fontsize=9)
    fig.tight_layout()
    return _save(fig, figdir / "density.png")


def fig_batch(R: dict, figdir: Path) -> Path:
    """Batched breaking: cost against each error, per scene."""
    bat = R["batch"]
    metrics = ["peak", "envelope L2", "work", "1 - Jaccard", "crack count", "crack spacing"]
    fig = _fig(11, 6.5)
    for i, m in enumerate(metrics):
        ax = fig.add_subplot(2, 3, i + 1)
        for j, (s, res) in enumerate(bat.items()):
            xs, ys, ns = [], [], []
            for d in DELTAS:
                c = res["variants"][f"delta={d:g}"]
                xs.append(max(100 * c["errors"][m], FLOOR) if math.isfinite(c["errors"][m]) else np.nan)
                ys.append(1.0 / c["speedup_wall"])
                ns.append(1.0 / c["speedup_solves"])
            ax.plot(xs, ys, "o-", color=f"C{j}", label=f"{s}: wall", ms=4, lw=1)
            ax.plot(xs, ns, "o:", color=f"C{j}", mfc="none", label=f"{s}: solves", ms=4, lw=0.8)
            for x, y, d in zip(xs, ns, DELTAS):
                ax.annotate(f"{d:g}", (x, y), textcoords="offset points", xytext=(3, -8), fontsize=5)
        ax.axvline(1.0, color="r", lw=0.7, ls="--")
        ax.set_xscale("log")
        ax.set_xlabel(f"{m} (%)" if m == "1 - Jaccard" else f"{m} error (%)")
        ax.set_ylabel("cost / exact")
        if i == 0:
            ax.legend(fontsize=5, ncol=2)
    fig.suptitle("Batched breaking: cost against error; filled: wall time, hollow: solves "
                 "(labels: delta); red: 1 %; errors below "
                 f"{FLOOR:g} % drawn at it", fontsize=9)
    fig.tight_layout()
    return _save(fig, figdir / "batch.png")


def fig_curves(R: dict, figdir: Path) -> Path:
    """Envelope curves of the exact, batched and inverse-P runs."""
    bat = R["batch"]
    fig = _fig(11, 6.5)
    for i, (s, res) in enumerate(bat.items()):
        ax = fig.add_subplot(2, 3, i + 1)
        st = np.asarray(res["sawtooth"])
        ax.plot(1e3 * np.r_[0, st[:, 0]], 1e-3 * np.r_[0, st[:, 1]], color="0.75", lw=0.5,
                label="exact, saw-tooth")
        for v, (x, y) in res["curves"].items():
            ax.plot(1e3 * np.asarray(x), 1e-3 * np.asarray(y), lw=1.6 if v == "exact" else 0.9,
                    ls="--" if v == "inverse-P" else "-", label=v)
        ax.set_title(s, fontsize=9)
        ax.set_xlabel("displacement (mm)")
        ax.set_ylabel("envelope force (kN)")
        if i == 0:
            ax.legend(fontsize=6)
    fig.suptitle("Envelope curves (running max) of the exact, batched and inverse-P runs; grey: the exact "
                 "saw-tooth", fontsize=9)
    fig.tight_layout()
    return _save(fig, figdir / "curves.png")


def fig_criterion(R: dict, figdir: Path) -> Path:
    """The inverse-P criterion: cost against its errors."""
    bat = R["batch"]
    fig = _fig(7, 4)
    ax = fig.add_subplot(1, 1, 1)
    for i, (s, res) in enumerate(bat.items()):
        c = res["variants"]["inverse-P"]
        for m, mk in (("peak", "o"), ("envelope L2", "s"), ("1 - Jaccard", "^")):
            ax.plot(max(100 * c["errors"][m], FLOOR), 1 / c["speedup_wall"], mk, color=f"C{i}",
                    label=f"{s}: {m}")
    ax.axvline(1.0, color="r", lw=0.7, ls="--")
    ax.set_xscale("log")
    ax.set_xlabel("error of inverse-P against exact (%)")
    ax.set_ylabel("wall time / exact")
    ax.legend(fontsize=5, ncol=2)
    ax.set_title("Criterion: inverse-P against exact", fontsize=9)
    fig.tight_layout()
    return _save(fig, figdir / "criterion.png")


def fig_refactor(R: dict, figdir: Path) -> Path:
    """Refactorization policies: cost against drift."""
    ref = R["refactor"]
    fig = _fig(10, 4)
    for i, (s, res) in enumerate(ref.items()):
        ax = fig.add_subplot(1, len(ref), i + 1)
        same = [v for v, d in res["variants"].items() if d["same_as_default"]]
        for v, d in res["variants"].items():
            if v in same and v != DEFAULT_TOL:
                continue
            label = f"{', '.join(same)} (the same run)" if v == DEFAULT_TOL and len(same) > 1 else v
            err = max(d["lambda_max_rel"], d["envelope_l2"], d["u1_rel"] if math.isfinite(d["u1_rel"]) else 0)
            ax.plot(max(err, 1e-17), 1 / d["speedup_wall"], "o", ms=4)
            ax.annotate(label, (max(err, 1e-17), 1 / d["speedup_wall"]), textcoords="offset points",
                        xytext=(3, 3 if v != DEFAULT_TOL else -9), fontsize=6)
        ax.axhline(1.0, color="0.5", lw=0.5)
        ax.set_xscale("log")
        ax.set_xlabel("drift error vs refactor_every = 1 (max of lambda, u1, envelope)")
        ax.set_ylabel("wall time / (refactor_every = 1)")
        ax.set_title(f"{s} ({res['particles']} particles, {res['ref']['events']} events)", fontsize=9)
    fig.suptitle("Refactorization policy", fontsize=9)
    fig.tight_layout()
    return _save(fig, figdir / "refactor.png")


def figures(R: dict, figdir: Path) -> dict:
    """Every figure of the study in ``figdir``: {name: path}."""
    figdir.mkdir(parents=True, exist_ok=True)
    return {"density": fig_density(R, figdir), "batch": fig_batch(R, figdir), "curves": fig_curves(R, figdir), "criterion": fig_criterion(R, figdir), "refactor": fig_refactor(R, figdir)}


def _save(fig, path: Path) -> Path:
    """Write the figure to ``path``."""
    fig.savefig(path)
    return path
