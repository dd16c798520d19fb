"""The Mivelaz tie at 15 particles per metre (scenes/mivelaz_tie_fine.toml) under rigid bond and
under bond slip (``[[rebar]] bond = "slip"``, MC2010's tau(s), good bond, pull-out, f_cm 39 MPa),
over seeds with `tdem sweep`, to 1.0 per mille, against Eurocode 2; writes the "tie-slip" section
of docs/validation.md.

    nice .venv/bin/python tools/validate/tie.py --seeds 1-5
    nice .venv/bin/python tools/validate/tie.py --seeds 1-3 --length 1.25
    nice .venv/bin/python tools/validate/tie.py --seeds 1-3 --length 1.25 --variants parallel
    nice .venv/bin/python tools/validate/tie.py --seeds 1-3 --length 1.25 --density 1.5 --variants embedded

Both variants are the fine scene stopped at 1.04 per mille (5.2 mm; its events up to there are
the full scene's), the slip one with ``bond = "slip"`` and ``bond_f_cm = 39e6`` added to every bar:
out/tie-bond/tie_rigid.toml and tie_slip.toml, swept into out/tie-bond/rigid/ and slip/ (a rerun
skips the finished seeds). ``--length L``: a piece of the tie L long (its bars and box cut to L,
15 particles per metre kept, snapshots every 50 events), into out/tie-bond/<L>m/. ``--density F``:
every cell count times F (F x 15 particles per metre), into a density-F folder below. ``--no-run``
reads the finished seeds only. ``--variants``: which of them (default rigid,slip); ``parallel``
is the rigid-bond scene with ``link = "parallel"`` on every bar (the concrete link between two
bar particles kept, the steel beam beside it), written alone into a section of its own
("tie-parallel").
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from tdem.scene import load_scene
from tdem.studies import bond_tie, members
from tdem.studies.report import machine, machine_line, replace_section
from tdem.sweep import parse_seeds, run_sweep

ROOT = Path.cwd()
E_C, F_T = 32e9, 2.6e6          # scenes/concrete/mivelaz_3d.toml, as measured by tdem calibrate
F_CM = "39e6"                   # Pa: Mivelaz's concrete (scenes/mivelaz_tie.toml), as the scenes write it
FINE = ROOT / "scenes" / "mivelaz_tie_fine.toml"
OUT = ROOT / "out" / "tie-bond"
STOP, STOP_TO_1 = "stop_displacement = 0.0075\n", "stop_displacement = 0.0052\n"
NAME = 'name = "mivelaz-tie-fine"'
LINK = 'link = "composite"\n'
STRAIN = 1.0e-3
VARIANTS = {"rigid": "rigid bond", "slip": "slip bond", "parallel": "rigid bond, parallel link",
            "embedded": "slip bond, embedded bars", "embedded-rigid": "rigid bond, embedded bars"}
TARGETS = {"k0_ratio": (0.95, 1.05), "s_mean": (0.8, 1.2), "ratio": (0.75, 1.25), "ratio_cover": (0.75, 1.25), "s_cover": (0.8, 1.2), "resolved": (0.5, 1.0),
           "k_t": (0.45, 0.75),
           "F_cr": (0.93, 1.07)}


def variant(bond: str, length: float | None = None, density: float = 1.0) -> Path:
    """The fine scene stopped at 5.2 mm, named tie-fine-<bond>, with bond slip on every bar for
    ``bond`` = "slip": out/tie-bond/tie_<bond>.toml; with ``length``, a piece of it that long
    (box, bars and cells along x cut, the stop at the same mean strain, snapshots every 50
    events): out/tie-bond/<length>m/tie_<bond>.toml; with ``density`` other than 1, every cell
    count times it (the same concrete: brittle beams' stresses do not change when the lattice is
    scaled), into a folder density-<density> below."""
    text = FINE.read_text()
    assert text.count(STOP) == 1 and text.count(NAME) == 1 and text.count(LINK) == 24, f"{FINE}: changed"
    text = text.replace(STOP, STOP_TO_1).replace(NAME, f'name = "tie-fine-{bond}"')
    if bond == "slip":
        text = text.replace(LINK, LINK + f'bond = "slip"\nbond_f_cm = {F_CM}\n')
    elif bond == "parallel":
        text = text.replace(LINK, 'link = "parallel"\n')
    elif bond == "embedded":
        text = text.replace(LINK, f'link = "embedded"\nbond = "slip"\nbond_f_cm = {F_CM}\n')
    elif bond == "embedded-rigid":
        text = text.replace(LINK, 'link = "embedded"\n')
    folder = OUT
    if length is not None:
        import tomllib
        from tdem.io import scene_toml
        d = tomllib.loads(text)
        full = d["geometry"]["box"][0]
        d["geometry"]["box"][0] = length
        d["lattice"]["cells"][0] = round(d["lattice"]["cells"][0] * length / full)
        for bar in d["rebar"]:
            bar["points"][-1][0] = length
        d["analysis"]["stop_displacement"] *= length / full
        d["output"]["every"] = 50
        d["name"] = f"tie-{length:g}m-{bond}"
        text = scene_toml(d)
        folder = OUT / f"{length:g}m"
    if density != 1.0:
        import tomllib
        from tdem.io import scene_toml
        d = tomllib.loads(text)
        d["lattice"]["cells"] = [round(c * density) for c in d["lattice"]["cells"]]
        d["analysis"]["max_events"] = round(d["analysis"]["max_events"] * max(density, 1.0) ** 3)
        d["name"] = f"{d['name']}-density-{density:g}"
        text = scene_toml(d)
        folder = folder / f"density-{density:g}"
    dst = folder / f"tie_{bond}.toml"
    dst.parent.mkdir(parents=True, exist_ok=True)
    if not dst.is_file() or dst.read_text() != text:
        dst.write_text(text)
    return dst


def fmt(ms: tuple, scale: float = 1.0, digits: int = 3) -> str:
    m, s = ms
    return f"{m * scale:.{digits}f} ± {s * scale:.{digits}f}" if s == s else f"{m * scale:.{digits}f}"


def verdict(key: str, ms: tuple, ref: float, row: dict | None = None) -> str:
    """Whether the mean of ``ms`` lies in the target band of ``key`` about ``ref``; the cover
    zone's spacing also needs ``row``'s spacing resolved (it differs from the shuffled
    profile's on at least half the faces)."""
    lo, hi = TARGETS[key]
    if key == "s_cover" and row is not None and verdict("resolved", row["resolved"], 1.0) == "no":
        return "no"
    return "yes" if lo * ref <= ms[0] <= hi * ref else "no"


def table(stats: dict, ref: dict, seeds: dict) -> str:
    rows = [("seeds", {b: ", ".join(map(str, seeds[b])) for b in stats}, "", None),
            ("mean crack spacing in the cover zone (m; tdem.crack_cover: cracks crossing the bars, no width threshold)",
             {b: fmt(stats[b]["s_cover"]) for b in stats},
             f"EC2 s_rm = s_r,max / 1.7 = {ref['s_rm']:.3f}, within 20 %", ("s_cover", ref["s_rm"])),
            ("the same opening profiles, their gaps shuffled: mean spacing (m)",
             {b: fmt(stats[b]["s_cover_null"]) for b in stats}, "", None),
            ("faces whose spacing differs from their shuffled profile's (two-sided permutation test, p < 0.05)",
             {b: fmt(stats[b]["resolved"], 100, 0) + " %" for b in stats}, "at least half", ("resolved", 1.0)),
            ("opening profile's sd / mean over the gaps between cell layers",
             {b: fmt(stats[b]["cv_cover"], digits=2) for b in stats}, "", None),
            ("cracks crossing the bars' cover zone (per face)",
             {b: fmt(stats[b]["n_cover"], digits=1) for b in stats}, "", None),
            ("largest cover-zone width (mm)", {b: fmt(stats[b]["w_cover"], 1e3) for b in stats}, "", None),
            ("largest cover-zone width / w_k", {b: fmt(stats[b]["ratio_cover"], digits=2) for b in stats}, "0.75 to 1.25",
             ("ratio_cover", 1.0)),
            ("mean crack spacing, axial profile (m; tdem.metrics.axial_cracks: peaks of 20 um and more)",
             {b: fmt(stats[b]["s_mean"]) for b in stats}, "", None),
            ("w_max / w_k, axial profile", {b: fmt(stats[b]["ratio"], digits=2) for b in stats}, "", None),
            ("largest width w_max, axial profile (mm)", {b: fmt(stats[b]["w_max"], 1e3) for b in stats}, "", None),
            ("EC2 w_k (mm)", {b: fmt(stats[b]["w_k"], 1e3) for b in stats}, "", None),
            ("k_t", {b: fmt(stats[b]["k_t"], digits=2) for b in stats}, "0.45 to 0.75 (EC2: 0.6 short-term)",
             ("k_t", 1.0)),
            ("pre-cracking stiffness k0 (GN/m); over the transformed section (E_c A_c + (E_s - E_c) A_s) / L_n",
             {b: fmt(stats[b]["k0"], 1e-9, 3) + "; " + fmt(stats[b]["k0_ratio"], digits=3) for b in stats},
             "within 5 %", ("k0_ratio", 1.0)),
            ("first cracking (kN)", {b: fmt(stats[b]["F_cr"], 1e-3, 0) for b in stats},
             f"f_t (A_c + (n - 1) A_s) = {ref['F_tr'] / 1e3:.0f}, within 7 %", ("F_cr", ref["F_tr"])),
            ("cracks (tdem.metrics.tie_stage)", {b: fmt(stats[b]["n"], digits=1) for b in stats}, "", None),
            ("cracks wider than 0.05 mm", {b: fmt(stats[b]["n_05"], digits=1) for b in stats}, "", None),
            ("cracks wider than 0.10 mm", {b: fmt(stats[b]["n_10"], digits=1) for b in stats}, "", None),
            ("intact concrete between cracks", {b: fmt(stats[b]["intact"], 100, 1) + " %" for b in stats}, "", None),
            ("mean strain of the snapshot (per mille)", {b: fmt(stats[b]["strain"], 1e3, 3) for b in stats}, "", None),
            ("particles (with steel nodes) / dofs", {b: f"{stats[b]['particles'][0]:.0f} / {stats[b]['dofs'][0]:.0f}"
                                                     for b in stats}, "", None),
            ("events to 1.04 per mille", {b: fmt(stats[b]["events"], digits=0) for b in stats}, "", None),
            ("seconds per event", {b: fmt(stats[b]["per_event"], digits=3) for b in stats}, "", None)]
    names = list(stats)
    out = ["| quantity | " + " | ".join(VARIANTS[b] for b in names) + " | target | met (" +
           ", ".join(names) + ") |", "|---|" + "---:|" * len(names) + "---|---|"]
    for label, vals, target, check in rows:
        met = ", ".join(verdict(check[0], stats[b][check[0]], check[1], stats[b]) for b in names) if check else ""
        out.append(f"| {label} | " + " | ".join(vals[b] for b in names) + f" | {target} | {met} |")
    return "\n".join(out)


SUMMARY = (("k0_ratio", 1.0, "pre-cracking stiffness"), ("F_cr", "F_tr", "first cracking"),
           ("s_cover", "s_rm", "mean spacing"), ("resolved", 1.0, "a spacing that differs from its shuffled profile's"),
           ("ratio_cover", 1.0, "w_max / w_k"), ("k_t", 1.0, "k_t"))


def summary_lines(stats: dict, ref: dict) -> list[str]:
    """Per variant, the targets of the table it meets and misses (means over the seeds)."""
    out = []
    for b in stats:
        got = {True: [], False: []}
        resolved = verdict("resolved", stats[b]["resolved"], 1.0) == "yes"
        for key, r, name in SUMMARY:
            if key == "ratio_cover" and not resolved:
                name += " (of cracks the profile does not resolve)"
            got[verdict(key, stats[b][key], ref[r] if isinstance(r, str) else r, stats[b]) == "yes"].append(name)
        out.append(f"- **{VARIANTS[b]}**: meets {', '.join(got[True]) or 'none'}; misses {', '.join(got[False]) or 'none'}.")
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="1-5", help="seeds of both variants (tdem sweep)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--no-run", action="store_true", help="read the finished seeds only")
    p.add_argument("--length", type=float, default=None, help="a piece of the tie this long (m)")
    p.add_argument("--density", type=float, default=1.0, help="cells in each direction times this")
    p.add_argument("--variants", default="rigid,slip", help="comma-separated: " + ", ".join(VARIANTS))
    args = p.parse_args()
    variants = args.variants.split(",")
    if not variants or any(v not in VARIANTS for v in variants):
        p.error(f"--variants: each of {', '.join(VARIANTS)}, got {args.variants}")
    t0 = time.perf_counter()
    info = machine(ROOT)
    numbers = parse_seeds(args.seeds)
    ref = members.tie_references(load_scene(variant("rigid", args.length, args.density)), E_C, F_T)
    eps_cr = load_scene(FINE).concrete.eps_cr
    stats, seeds = {}, {}
    for bond in variants:
        scene = variant(bond, args.length, args.density)
        out = scene.parent / bond
        if not args.no_run:
            res = run_sweep(scene, numbers, out, workers=args.workers)
            if res.failed:
                raise SystemExit(f"error: {bond}: seeds failed: {res.failed}")
        done = [n for n in numbers if (out / f"seed-{n}" / "summary.json").is_file()]
        if not done:
            raise SystemExit(f"error: {bond}: no finished seed in {out}")
        seeds[bond] = done
        stats[bond] = bond_tie.over_seeds([bond_tie.tie_seed(out / f"seed-{n}", ref, STRAIN, eps_cr,
                                                             load_scene(scene))
                                           for n in done])
    piece = (f" --length {args.length:g}" if args.length is not None else "") + \
        (f" --density {args.density:g}" if args.density != 1.0 else "")
    chosen = "" if variants == ["rigid", "slip"] else f" --variants {args.variants}"
    cmd = f"nice .venv/bin/python tools/validate/tie.py --seeds {args.seeds}{piece}{chosen}"
    length = load_scene(variant("rigid", args.length, args.density)).geometry.box[0]
    cells = load_scene(variant("rigid", args.length, args.density)).lattice.cells
    parallel = variants == ["parallel"]
    embedded = any(v.startswith("embedded") for v in variants)
    law = ("MC2010's tau(s), good bond, pull-out, "
           f"f_cm = {float(F_CM) / 1e6:g} MPa: tau_max = 2.5 sqrt(f_cm), s1 = 1 mm, s2 = 2 mm, s3 = 0.6 phi, "
           "tau_f = 0.4 tau_max; docs/model.md, \"Bond slip\"")
    what = ("with `link = \"parallel\"` on every bar (rigid bond: the concrete link between two "
            "bar particles kept as a concrete beam, the steel beam beside it; docs/model.md, "
            "section 6)" if parallel else
            f"with `link = \"embedded\"` on every bar (no nucleus moved: a steel node where the bar "
            f"crosses each cell, a bond link on the rigid arm to the cell's particle; docs/model.md, "
            f"\"Embedded bars\"), as {' and '.join(VARIANTS[v] for v in variants)}"
            + (f" ({law})" if "embedded" in variants else " (each bond link as stiff along the bar as across it)")
            + ("; rigid bond on embedded bars is the shipped `scenes/mivelaz_tie_embedded.toml`"
               if "embedded-rigid" in variants and args.length is None else "")
            if embedded else
            "once as it is (rigid bond, the paper's) and once with `bond = \"slip\"` on every bar "
            f"({law})")
    title = ("## The tie with parallel links under rigid bond" if parallel else
             "## The tie with embedded bars" if embedded else
             "## The tie under bond slip: rigid and MC2010 bond side by side")
    text = "\n".join([
        title + (f" ({args.length:g} m piece)" if args.length is not None else "")
        + (f", {args.density:g} x the cells ({cells[0] / length:g} particles per metre)" if args.density != 1.0 else ""),
        "",
        f"`scenes/mivelaz_tie_fine.toml` ({'' if parallel or embedded else 'composite bars, '}the calibrated Mivelaz "
        "concrete: E_c 32 GPa, "
        f"f_t 2.6 MPa){' as a piece' if args.length is not None else ''} {length:g} m long "
        f"({' x '.join(map(str, cells))} cells, {cells[0] / length:g} particles per metre) stopped at "
        f"1.04 per mille, {what}, with `tdem sweep`. At the snapshot nearest "
        f"{STRAIN * 1e3:.1f} per mille: the cracks in the bars' cover zone by `tdem.crack_cover` (docs/engineering.md, "
        "\"Crack width in the cover zone\": the zone's opening profile over the gaps between layers of cells, one "
        "crack per local maximum, crossing the bars where it separates half the zone; no width threshold), the "
        "same profiles with their gaps in random order (`shuffled_spacing`, 200 orders: the spacing a profile "
        "without spatial structure reads; a face's spacing is resolved where it differs from theirs at p < 0.05, "
        "and the mean spacing counts as met only where it is resolved on at least half the faces) and their "
        "sd / mean; beside them the axial profile of the mean "
        "displacement (`tdem.studies.members.tie_seed`: `axial_cracks`, concrete particles off the bars, "
        "peaks of 20 um and more, maxima more than two gaps apart never merged), its crack counts over width "
        "thresholds, and the share of intact concrete: "
        "the gaps between neighbouring cell columns, layer by layer through the thickness, whose axial "
        f"strain stays below the beams' eps_cr = {eps_cr * 1e6:.1f}e-6 (`tdem.studies.bond_tie.intact_share`). "
        f"References (tdem.references): EC2 s_r,max = {ref['s_rmax']:.3f} m, s_rm = {ref['s_rm']:.3f} m, "
        f"w_k at each snapshot's steel stress, first cracking f_t (A_c + (n - 1) A_s) = {ref['F_tr'] / 1e3:.0f} kN. "
        "Mean ± sample sd over the seeds.",
        "",
        f"`{cmd}` (this invocation {time.perf_counter() - t0:.0f} s; finished seeds are skipped). "
        + machine_line(info),
        "",
        table(stats, ref, seeds),
        "",
        *summary_lines(stats, ref),
        ""])
    replace_section(ROOT / "docs" / "validation.md", text,
                    ("tie-parallel" if parallel else "tie-embedded" if embedded else "tie-slip")
                    + (f"-{args.length:g}m" if args.length is not None else "")
                    + (f"-density-{args.density:g}" if args.density != 1.0 else ""))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
