"""The Mivelaz tie under rigid bond and under bond slip (``[[rebar]] bond = "slip"``), seed by
seed, against Eurocode 2: the crack measures of a finished run folder at one mean strain.

Plain numpy on what tdem.results reads; the references are tdem.references (through
tdem.studies.members.tie_references), the cracks tdem.metrics.axial_cracks.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import io, metrics
from ..bond import steel_nodes
from ..references import transformed_axial_stiffness
from ..results import read_curve, read_lattice, read_summary, snapshot_files
from . import members
from .variants import layer_length

WIDTHS = (0.05e-3, 0.10e-3)        # crack count thresholds (m)


def intact_share(lat, u: np.ndarray, eps_cr: float) -> float:
    """The share of intact concrete between the cracks: over every layer of grid cells through
    the thickness (z) and every gap between neighbouring cell columns along x, the share of gaps
    whose axial strain (the difference of the columns' mean ux over that of their mean nuclei x,
    concrete particles only: steel nodes left out) stays below ``eps_cr``."""
    conc = ~steel_nodes(lat)
    layer, col = lat.cell_index[:, 2], lat.cell_index[:, 0]
    below, total = 0, 0
    for k in np.unique(layer[conc]):
        m = conc & (layer == k)
        ks = np.unique(col[m])
        ux = np.array([u[m & (col == i), 0].mean() for i in ks])
        xs = np.array([lat.points[m & (col == i), 0].mean() for i in ks])
        strain = np.diff(ux) / np.diff(xs)
        below += int(np.sum(strain < eps_cr))
        total += len(strain)
    return below / total


def tie_seed(out: str | Path, ref: dict, strain: float, eps_cr: float, scene=None) -> dict:
    """One seed's run folder at the snapshot nearest ``strain``: first cracking (N), cracks,
    mean spacing (m), w_max and EC2's w_k (m), k_t (tdem.studies.members.tie_seed), the share of
    intact concrete (``intact_share``), the crack counts at the widths of ``WIDTHS``, and the
    run's events and seconds per event, the first event's stiffness k0 (N/m) and its ratio to the
    transformed section's (E_c A_c + (E_s - E_c) A_s) / L_n (L_n between the first and last grid
    layers: where the supports and the load act); with ``scene``, the cracks' widths in the bars' cover
    zone too (tdem.crack_cover: "w_cover", "ratio_cover" = w_cover / w_k, "n_cover", "s_cover", the profiles' "cv_cover" and
    shuffled spacing "s_cover_null", "resolved": tdem.studies.members.tie_stage_at)."""
    out = Path(out)
    seed = members.tie_seed(out, ref, (strain,), scene=scene)
    st = seed["stages"][0]
    curve, lat, files = read_curve(out), read_lattice(out), snapshot_files(out)
    snap = io.read_npz(files[members.snapshot_near(curve, files, strain, ref["L"])])
    u = float(snap["load_factor"]) * snap["u1"]
    counts = [len(metrics.axial_cracks(lat, u, ref["f_t"] / ref["E_c"], w_min=w, merge_gaps=2)[0])
              for w in WIDTHS]
    summary = read_summary(out)
    k_tr = transformed_axial_stiffness(ref["E_c"], ref["A_c"], ref["E_s"], ref["A_s"], layer_length(lat))
    return {"F_cr": seed["F_cr"], "k0": seed["k0"], "k0_ratio": seed["k0"] / k_tr, "strain": st["strain"], "n": st["n"], "s_mean": st["s_mean"],
            "w_max": st["w_max"], "w_k": st["w_k"], "ratio": st["w_max"] / st["w_k"], "k_t": st["k_t"],
            "intact": intact_share(lat, u, eps_cr), "n_05": counts[0], "n_10": counts[1],
            "events": summary["events"], "per_event": summary["seconds_per_event"],
            "wall": summary["wall_seconds"], "particles": summary["particles"], "dofs": summary["dofs"],
            **({"w_cover": st["w_cover_max"], "ratio_cover": st["w_cover_max"] / st["w_k"], "n_cover": st["n_cover"],
                "s_cover": st["s_cover"], "cv_cover": st["cv_cover"], "s_cover_null": st["s_cover_null"],
                "resolved": st["resolved"]}
               if "w_cover_max" in st else {})}


def over_seeds(rows: list[dict]) -> dict:
    """(mean, sample sd) over the seeds of every field of ``tie_seed``."""
    return {k: metrics.mean_sd([r[k] for r in rows]) for k in rows[0]}
