"""Figures of the structural cases (tdem.studies.structural): the tie's force-strain curve and crack
openings, the beam's load-deflection curve and crack openings, broken facets of snapshots seen
along an axis."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.colors import Normalize

from ..figures import agg_figure, save_png
from ..metrics import envelope
from ..references import PERA_TEST, SSNL119, ec2_strain_difference
from ..render import CRACK_CMAP, load_view
from ..results import crack_history, read_curve
from .structural import F_T


def fig_tie_curve(out: Path, res: dict, png: Path) -> Path:
    """Force against mean strain of the tie, with its envelope and references."""
    c = read_curve(out)
    L = res["L"]
    eps = np.concatenate([[0], c[:, 2] / L]) * 1e3
    f = np.concatenate([[0], c[:, 3]]) / 1e6
    fig = agg_figure((7.0, 4.6))
    ax = fig.add_subplot()
    ax.plot(eps, f, lw=0.5, color="0.55", label="every event (saw-tooth)")
    xe, fe = envelope(eps, f)
    ax.plot(xe, fe, lw=2.0, color="C3", label="envelope")
    e_top = eps.max()
    x = np.linspace(0, e_top, 50)
    ax.plot(x, res["k_tr"] * x / 1e3 * L / 1e6, "--", color="C0", lw=1.2,
            label=f"transformed section ({res['k_tr'] / 1e9:.2f} GN/m)")
    ax.plot(x, res["k_tr_remeshed"] * x / 1e3 * L / 1e6, "--", color="C1", lw=1.0,
            label=f"same, $E_c$ of the remeshed lattice ({res['k_tr_remeshed'] / 1e9:.2f} GN/m)")
    ax.plot(x, res["k_steel"] * x / 1e3 * L / 1e6, ":", color="k", lw=1.2,
            label=f"bare steel $E_sA_s/L_n$ ({res['k_steel'] / 1e6:.0f} MN/m)")
    ax.axhline(res["F_ft_Ac"] / 1e6, color="C2", lw=1.0, ls="-.", label=r"$f_t A_c$ (2.6 MPa)")
    ax.axhline(res["F_lattice"] / 1e6, color="C4", lw=1.0, ls="-.",
               label=f"lattice capacity ($f_{{t,lat}}$ = {res['f_t_lattice'] / 1e6:.2f} MPa)")
    ax.set(xlim=(0, e_top * 1.02), ylim=(0, max(f.max(), res["F_ft_Ac"] / 1e6) * 1.15),
           xlabel="mean strain u / L (‰)", ylabel="force (MN)",
           title=f"Mivelaz tie, link = \"{res['link']}\": force-strain ({res['events']} events)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=7.5)
    return save_png(fig, Path(png))


def _projected(view, axes=(0, 1)):
    """Facet polygons projected on two axes, sorted by opening (widest drawn last)."""
    order = np.argsort(view.opening)
    polys = [view.facets[k][:, list(axes)] for k in order]
    return polys, view.opening[order]


def fig_crack_views(out: Path, events: list[int], png: Path, axes=(0, 1), labels=None,
                    title="", height=None, ylabel=None, faint: float = 0.0) -> Path:
    """Broken facets of several snapshots projected on a plane, coloured by opening (one colour
    scale for all), with the specimen outline and the bars."""
    views = [load_view(out, e) for e in events]
    top = max(float(v.opening.max()) if len(v.opening) else 0.0 for v in views) * 1e3
    norm = Normalize(0.0, max(top, 1e-6))
    lo, hi = views[0].lo[list(axes)], views[0].hi[list(axes)]
    w = 11.0
    row_h = height if height is not None else max(1.2, w * 0.85 * (hi[1] - lo[1]) / (hi[0] - lo[0]))
    fig = agg_figure((w, row_h * len(views) + 1.0))
    gs = fig.add_gridspec(len(views), 2, width_ratios=[60, 1])
    for r, v in enumerate(views):
        ax = fig.add_subplot(gs[r, 0])
        polys, op = _projected(v, axes)
        col = CRACK_CMAP(norm(op * 1e3))
        col[op * 1e3 < faint * top] = (0.82, 0.82, 0.82, 1.0)     # diffuse damage in grey
        ax.add_collection(PolyCollection(polys, facecolors=col, edgecolors=col, linewidths=0.5))
        ax.add_collection(LineCollection([bar[:, list(axes)] for bar in v.bars], colors="0.6", lw=0.6))
        ax.plot([lo[0], hi[0], hi[0], lo[0], lo[0]], [lo[1], lo[1], hi[1], hi[1], lo[1]], color="0.3", lw=0.8)
        ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect="equal")
        ax.set_ylabel(ylabel or "xyz"[axes[1]] + " (m)", fontsize=8)
        ax.tick_params(labelsize=7)
        lab = labels[r] if labels else ""
        ax.set_title(f"{lab}event {v.event}, force {v.force / 1e3:.0f} kN, "
                     f"{len(v.beams)} broken facets", fontsize=8.5, loc="left")
        if r == len(views) - 1:
            ax.set_xlabel("xyz"[axes[0]] + " (m)", fontsize=8)
    cax = fig.add_subplot(gs[:, 1])
    fig.colorbar(ScalarMappable(norm=norm, cmap=CRACK_CMAP), cax=cax, label="crack opening (mm)")
    if title:
        fig.suptitle(title, fontsize=10)
    return save_png(fig, Path(png))


def _finish_pair(fig, axes, title: str, png: Path) -> Path:
    """Grid and legend on each of two panels side by side, the title, the PNG file."""
    for a in axes:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="upper left")
    fig.suptitle(title, fontsize=10)
    return save_png(fig, Path(png))


def fig_tie_openings(out: Path, res: dict, png: Path) -> Path:
    """Widths of the first three cracks against the force (with Eurocode 2's w_k and w_m at the
    same steel stress F / A_s) and against the mean strain."""
    fig = agg_figure((11.0, 4.4))
    ax, bx = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    ff = np.asarray(res["snap_forces"]) / 1e6
    c = read_curve(out)
    strain = np.interp(res["snap_events"], c[:, 0], c[:, 2]) / res["L"] * 1e3
    for k, r in enumerate(res["first_three"]):
        w = np.asarray(r["width"]) * 1e3
        lab = f"crack {k + 1} (x = {r['x']:.2f} m, from event {r['appeared']})"
        on = w > 0
        ax.plot(ff[on], w[on], "o", ms=3.5, color=f"C{k}", label=lab)
        bx.plot(strain[on], w[on], "o", ms=3.5, color=f"C{k}", label=lab)
    fgrid = np.linspace(res["F_cr"] * 0.9, c[:, 3].max(), 100)
    d = ec2_strain_difference(fgrid / res["A_s"], F_T, res["rho_eff"], res["alpha_e"], res["E_s"])
    ax.plot(fgrid / 1e6, res["s_rmax"] * d * 1e3, "k-", lw=1.6,
            label=r"EC2 $w_k = s_{r,max}(\varepsilon_{sm}-\varepsilon_{cm})$, $\sigma_s = F/A_s$")
    ax.plot(fgrid / 1e6, res["s_rm"] * d * 1e3, "k:", lw=1.4, label=r"EC2 mean $w_m$ ($s_{r,max}/1.7$)")
    ax.set(xlabel="force (MN)", ylabel="crack width (mm)", ylim=(0, None), title="against the force")
    bx.set(xlabel="mean strain u / L (‰)", ylabel="crack width (mm)", ylim=(0, None),
           title="against the mean strain")
    return _finish_pair(fig, (ax, bx), "Mivelaz tie: widths of the first three cracks (jump of the "
                        "mean axial displacement across each crack)", png)


def fig_beam_curve(out: Path, res: dict, png: Path) -> Path:
    """Load against deflection of the beam (whole range and zoom) with its references."""
    c = read_curve(out)
    d = np.concatenate([[0], c[:, 2]]) * 1e3
    f = np.concatenate([[0], c[:, 3]]) / 1e3
    xe, fe = envelope(d, f)
    dd, pp = zip(*SSNL119)
    fig = agg_figure((11.0, 4.4))
    for k, ax in enumerate((fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2))):
        ax.plot(d, f, lw=0.5, color="0.55", label="every event (saw-tooth)")
        ax.plot(xe, fe, lw=2.0, color="C3", label="envelope")
        top = d.max() * (1.1 if k else 1.0)
        x = np.linspace(0, top, 20)
        ax.plot(x, res["k_theory"] * x / 1e3 / 1e3, "--", color="C0", lw=1.2,
                label=f"beam theory, uncracked ({res['k_theory'] / 1e6:.1f} MN/m)")
        ax.axhline(res["P_cr_lattice"] / 1e3, color="C4", lw=1.0, ls="-.",
                   label=f"$P_{{cr}}$ = 4 $M_{{cr}}$/L ($f_{{t,lat}}$ = {res['f_t_lattice'] / 1e6:.2f} MPa)")
        ax.axhline(2 * res["V_Rd_c"] / 1e3, color="C2", lw=1.0, ls=":",
                   label=f"EC2 shear resistance, no stirrups: 2 $V_{{Rc}}$ ({2 * res['V_Rd_c'] / 1e3:.0f} kN)")
        ax.plot(np.array(dd) * 1e3, np.array(pp) / 1e3, "s-" if k == 0 else "s", color="k", ms=6,
                mfc="none", lw=0.6, label="code_aster SSNL119 (3 points; steel plasticity)")
        if k == 0:
            ax.set(xlim=(0, 28.5), ylim=(0, 265), title="whole range")
        else:
            ax.set(xlim=(0, top), ylim=(0, f.max() * 1.25), title="zoom on this run")
        ax.set(xlabel="mid-span deflection (mm)", ylabel="total load (kN)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right" if k == 0 else "upper left")
    fig.suptitle(f"Pera beam: load-deflection ({res['events']} events)", fontsize=10)
    return save_png(fig, Path(png))


def fig_beam_openings(out: Path, res: dict, png: Path) -> Path:
    """Largest and mean facet opening of the two central cracks against the force and the
    deflection (tdem.results.crack_history, one point per snapshot)."""
    fig = agg_figure((11.0, 4.4))
    ax, bx = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    info = {r["id"]: r for r in res["flexural_big"]}
    for k, cid in enumerate(res["central_cracks"]):
        h = crack_history(out, crack=cid)
        on = h["facets"] > 0
        lab = f"crack {cid} (x = {info[cid]['first_x']:.2f} m)"
        for a, xv in ((ax, h["force"] / 1e3), (bx, h["displacement"] * 1e3)):
            a.plot(xv[on], h["opening_max"][on] * 1e3, "o", ms=4, color=f"C{k}", label=f"{lab}, max")
            a.plot(xv[on], h["opening_mean"][on] * 1e3, "^", ms=3.5, mfc="none", color=f"C{k}",
                   label=f"{lab}, mean")
    ax.set(xlabel="total load (kN)", ylabel="crack opening (mm)", ylim=(0, None), title="against the load")
    bx.set(xlabel="mid-span deflection (mm)", ylabel="crack opening (mm)", ylim=(0, None),
           title="against the deflection")
    return _finish_pair(fig, (ax, bx), "Pera beam: openings of the two central cracks", png)


def _stage_title(name: str) -> str:
    return (f"{name}: broken facets seen from above (x-y), coloured by opening "
            "(grey: opening below 15 % of the largest)")


def tie_figures(out: Path, res: dict, figdir: Path, stem: str, name: str) -> dict:
    """The tie's force-strain and crack-stage figures in ``figdir``: {figure: file name}."""
    labels = [f"stage {k + 1}: " for k in range(len(res["stages"]))]
    return {"curve": fig_tie_curve(out, res, figdir / f"{stem}_force_strain.png").name,
            "stages": fig_crack_views(out, res["stages"], figdir / f"{stem}_crack_stages.png",
                                      axes=(0, 1), labels=labels, title=_stage_title(name),
                                      faint=0.15).name}


def beam_figures(out: Path, res: dict, figdir: Path) -> dict:
    """The beam's load-deflection, crack and opening figures in ``figdir``: {figure: file name}."""
    return {"beam_curve": fig_beam_curve(out, res, figdir / "beam_force_deflection.png").name,
            "beam_cracks": fig_crack_views(
                out, res["stages"], figdir / "beam_cracks.png", axes=(0, 1), height=1.5,
                labels=["", ""],
                title="Pera beam: broken facets seen from the side (x-y), coloured by opening").name,
            "beam_openings": fig_beam_openings(out, res, figdir / "beam_crack_openings.png").name}


def fig_interface(outs: dict, rows: list[dict], png: Path) -> Path:
    """Envelopes of the beam runs ``outs`` ({factor: run folder}) of the interface study."""
    fig = agg_figure((7.5, 4.4))
    ax = fig.add_subplot()
    for r in rows:
        c = read_curve(outs[r["factor"]])
        xe, fe = envelope(np.concatenate([[0], c[:, 2]]) * 1e3, np.concatenate([[0], c[:, 3]]) / 1e3)
        ax.plot(xe, fe, lw=1.6, label=f"θ_cr,interface = {r['factor']:g} θ_cr: peak "
                f"{r['F_peak'] / 1e3:.0f} kN at {r['u_peak'] * 1e3:.1f} mm")
    dd, pp = zip(*SSNL119)
    ax.plot(np.array(dd) * 1e3, np.array(pp) / 1e3, "s", color="k", mfc="none", label="code_aster SSNL119")
    ax.set(xlabel="mid-span deflection (mm)", ylabel="total load (kN)", xlim=(0, None), ylim=(0, None),
           title="Pera beam: envelope against the interface threshold")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7.5, loc="lower right")
    return save_png(fig, Path(png))


def fig_member_curves(runs: dict, hand: dict, png: Path, title: str) -> Path:
    """Load against mid-span deflection of beam runs ({label: run folder}): the first run's
    saw-tooth path (every event) and every run's envelope, with code_aster SSNL119, the
    uncracked transformed section, the yield load 4 M_y / L and EC2's 2 V_Rc, and Pera's test."""
    fig = agg_figure((8.0, 5.0))
    ax = fig.add_subplot()
    for k, (label, out) in enumerate(runs.items()):
        c = read_curve(out)
        d, f = np.r_[0.0, c[:, 2]] * 1e3, np.r_[0.0, c[:, 3]] / 1e3
        if k == 0:
            ax.plot(d, f, lw=0.4, color="0.6", label=f"{label}: event path (saw-tooth)")
        ax.plot(*envelope(d, f), lw=2.0, color=f"C{3 + k}", label=f"{label}: envelope")
    dd, pp = zip(*SSNL119)
    ax.plot(np.r_[0.0, dd] * 1e3, np.r_[0.0, pp] / 1e3, "ks-", ms=6, mfc="none", lw=0.8,
            label="code_aster SSNL119")
    du, pu = zip(*PERA_TEST)
    ax.plot(np.array(du) * 1e3, np.array(pu) / 1e3, "k^:", ms=5, mfc="none", lw=0.8,
            label="Pera's test (as stored with SSNL119)")
    x = np.linspace(0.0, 4.0, 10)
    ax.plot(x, hand["k_theory"] * x / 1e6, "--", color="C0", lw=1.2,
            label=f"transformed section, uncracked ({hand['k_theory'] / 1e6:.1f} kN/mm)")
    ax.axhline(hand["P_y"] / 1e3, color="C2", lw=1.0, ls="-.", label=f"4 M_y / L ({hand['P_y'] / 1e3:.0f} kN)")
    ax.axhline(hand["P_Rc"] / 1e3, color="C1", lw=1.0, ls=":",
               label=f"EC2 2 V_Rc, no stirrups ({hand['P_Rc'] / 1e3:.0f} kN)")
    ax.set(xlim=(0, 28.5), ylim=(0, 280), xlabel="mid-span deflection (mm)", ylabel="total load (kN)",
           title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7.5, loc="lower right")
    return save_png(fig, Path(png))
