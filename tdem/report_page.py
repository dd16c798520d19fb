"""``tdem report OUT [-o FILE]``: one self-contained HTML page of a finished run.

The page holds the scene (name, dimension, size, cells, particles, beams), the concrete with its
parameters (and, when the scene's [concrete] came from ``tdem calibrate -o``, the values it was
calibrated to and its cell size), the bars and plates, the results with the stop reason in
words, the curve, the crack maps at the peak and at the end, the crack table, the reactions,
and the hand values of tdem.references that apply to the scene. Pictures are embedded (PNG as
base64): the file can be mailed or archived alone. Default ``OUT/report.html``.
"""
from __future__ import annotations

import argparse
import base64
import html
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import io, outdir
from .errors import TdemError

REPORT_NAME = "report.html"
CRACK_ROWS = 12            # the crack table lists the largest cracks (by area) of the last snapshot


# ----------------------------------------------------------------------------- reading the run
@dataclass
class Run:
    """What the page is made of, read from a finished run folder."""

    out: Path
    summary: dict
    record: dict | None
    curve: np.ndarray
    lat: object
    lo: np.ndarray
    hi: np.ndarray
    marks: dict
    events: list


def read_run(out: Path) -> Run:
    """The finished run in ``out``; a folder that is not one is a TdemError naming it."""
    from .plots import curve_marks
    from .record import read_scene_record
    from .results import snapshot_files
    state = outdir.folder_state(out) if out.is_dir() else \
        "a file" if out.exists() else "missing"
    if state != "finished" or not (out / "summary.json").is_file():
        raise TdemError(str(out), "OUT", f"not a finished tdem run folder ({state})", str(out))
    from .results import read_summary
    summary = read_summary(out)                 # a JSON object, or a TdemError naming the file
    try:
        curve = io.read_curve(out / "curve.csv")
        lat = io.load_lattice(out)
        lo, hi, _ = io.load_domain(out)
    except (OSError, ValueError, KeyError) as exc:
        raise TdemError(str(out), "OUT", f"damaged run files ({type(exc).__name__}: {exc})",
                        str(out)) from None
    return Run(out, summary, read_scene_record(out), curve, lat, np.asarray(lo, float),
               np.asarray(hi, float), curve_marks(out, curve), list(snapshot_files(out)))


# ----------------------------------------------------------------------------- formatting
def force(value: float) -> str:
    from .render import force_text
    return force_text(float(value))


def num(value, digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return f"{int(value):,}".replace(",", "\u202f")
    return f"{float(value):.{digits}g}"


def mm(value: float) -> str:
    return f"{1e3 * float(value):.4g} mm"


def mpa(value: float) -> str:
    return f"{float(value) / 1e6:.4g} MPa"


def table(rows: list, head: list | None = None, cls: str = "") -> str:
    """An HTML table of already formatted cells (escaped here)."""
    out = [f'<table class="{cls}">' if cls else "<table>"]
    if head:
        out.append("<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in head) + "</tr>")
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>")
    return "\n".join(out + ["</table>"])


def png_tag(data: bytes, alt: str) -> str:
    b64 = base64.b64encode(data).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{b64}">'


# ----------------------------------------------------------------------------- sections
def scene_rows(run: Run) -> list:
    s, rec, lat = run.summary, run.record or {}, run.lat
    size = run.hi - run.lo
    rows = [("scene", s.get("scene", "?")), ("dimension", f"{s.get('dim', lat.dim)}D"),
            ("seed", s.get("seed", "?")),
            ("size", " \u00d7 ".join(f"{x:.4g}" for x in size) + " m"
             + (f", thickness {lat.thickness:.4g} m" if lat.dim == 2 else ""))]
    cells = (rec.get("lattice") or {}).get("cells")
    if cells:
        times = " \u00d7 "
        cell = times.join(f"{1e3 * h:.4g}" for h in lat.spacing)
        rows.append(("lattice cells", times.join(map(str, cells)) + f" (cell {cell} mm, randomness "
                     f"{rec['lattice'].get('randomness', 1.0):g})"))
    rows += [("particles", num(s.get("particles"))), ("beams", num(s.get("beams"))),
             ("steel beams", num(s.get("steel_beams", 0))), ("interface beams", num(s.get("interface_beams", 0))),
             ("degrees of freedom", num(s.get("dofs")))]
    a = rec.get("analysis") or {}
    if a:
        kind = a.get("kind", "?")
        if kind == "uniaxial":
            kind += f" ({a.get('mode')}, axis {'xyz'[a['axis']] if isinstance(a['axis'], int) else a['axis']}, " \
                    f"{a.get('platens')} platens)"
        rows.append(("analysis", kind))
    return rows


def concrete_section(run: Run) -> str:
    rec = run.record
    if rec is None:
        return "<p>The run folder does not record its scene (no scene.json): the concrete is not known here.</p>"
    c = rec["concrete"]
    units = {"E_b": ("Pa", "beam modulus"), "alpha": ("", "inertia factor"),
             "eps_cr": ("", "critical strain"), "theta_cr": ("rad", "critical rotation"),
             "nu_b": ("", "torsion (3D)"), "G_F": ("J/m\u00b2", "softening energy"),
             "teeth": ("", "saw-tooth steps"), "failure": ("", "failure law")}
    rows = [(k, num(v) if not isinstance(v, str) else v, units.get(k, ("", ""))[0], units.get(k, ("", ""))[1])
            for k, v in c.items() if v is not None and not (k == "teeth" and not c.get("G_F"))]
    text = table(rows, ["key", "value", "unit", "meaning"])
    src = rec.get("concrete_source")
    if src:
        f = src.get("flags", {})
        targets = [(name, f[k], unit) for k, name, unit in
                   (("E", "E", "Pa"), ("nu", "\u03bd", ""), ("ft", "f_t", "Pa"), ("fc", "f_c", "Pa"),
                    ("GF", "G_F", "J/m\u00b2")) if k in f]
        cell = f.get("cell") or (f"{f['cells']} cells" if "cells" in f else "?")
        text += ("<p>Calibrated by <code>" + html.escape(src["command"]) + "</code>: targets " +
                 ", ".join(f"{n} = {html.escape(v)} {u}".rstrip() for n, v, u in targets) +
                 f", at the cell size {html.escape(str(cell))} m"
                 + (f" ({f['dim']}D)" if "dim" in f else "") + ".")
        if src.get("measured"):
            text += " Measured with the fitted values: " + html.escape(src["measured"]) + "."
        text += "</p>"
        if "cell" in f:
            try:
                if not np.allclose(run.lat.spacing, float(f["cell"]), rtol=0.02):
                    text += ('<p class="warn">This lattice\'s cell (' +
                             ", ".join(f"{1e3 * h:.4g}" for h in run.lat.spacing) +
                             " mm) is not the cell the concrete was calibrated at: its strengths "
                             "differ from the targets.</p>")
            except ValueError:
                pass
    else:
        text += "<p>The [concrete] table of this scene was not written by <code>tdem calibrate</code>.</p>"
    return text


def rebar_section(run: Run) -> str:
    rec = run.record
    if rec is None or not (rec.get("rebars") or rec.get("plates")):
        return "<p>No bars, no plates.</p>"
    rows = []
    for k, b in enumerate(rec.get("rebars", [])):
        pts = np.asarray(b["points"], float)
        length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
        rows.append((f"rebar[{k}]", f"{1e3 * b['diameter']:.4g} mm", f"{b['E'] / 1e9:.4g} GPa",
                     mpa(b["f_y"]) if b.get("f_y") else "elastic", f"{length:.4g} m",
                     b.get("link", "replace") + ("" if b.get("steel", True) else ", no steel")))
    text = table(rows, ["bar", "diameter", "E", "f_y", "length", "link"]) if rows else ""
    plates = rec.get("plates", [])
    if plates:
        text += f"<p>{len(plates)} bearing plate(s): elastic steel, never broken.</p>"
    return text


def result_rows(run: Run) -> list:
    from .plots import curve_scales
    from .record import stop_words
    s, c = run.summary, run.curve
    rows = [("stop", stop_words(s, run.record)), ("events", num(s.get("events"))),
            ("broken beams", num(s.get("broken_beams")))]
    if not len(c):
        return rows + [(k, num(s[k])) for k in ("E_x", "E_y", "E_z", "nu_x", "nu_y", "nu_z") if k in s]
    fx, _, fy, _, xu, yu = curve_scales(run.out, c)
    for key, name in (("first_cracking", "first cracking (first concrete beam broken)"),
                      ("first_yield", "first yield (first secant step of a steel beam)"),
                      ("peak", "peak"), ("stop", "last event")):
        k = run.marks.get(key)
        if k is not None:
            rows.append((name, f"{abs(c[k, 3]) * fy:.4g} {yu} at {c[k, 2] * fx:.4g} {xu}, event {int(c[k, 0])}"))
    if "peak_stress" in s:
        rows += [("peak stress", mpa(s["peak_stress"])), ("strain at peak", f"{1e3 * s['strain_at_peak']:.4g} \u2030"),
                 ("E (intact)", f"{s['E'] / 1e9:.4g} GPa"), ("\u03bd (intact)", num(s["nu"])),
                 ("fracture energy", f"{s['fracture_energy']:.4g} J/m\u00b2")]
    if "steel_yielded" in s:
        rows.append(("steel beams past yield", num(s["steel_yielded"])))
    if s.get("stop_detail"):
        rows.append(("stop detail", s["stop_detail"]))
    return rows


def snapshot_before(events: list, event: int) -> int:
    """The last snapshot at or before ``event`` (the first snapshot if none is)."""
    before = [e for e in events if e <= event]
    return before[-1] if before else events[0]


def force_cells(values: list[float]) -> list[str]:
    """Forces in the unit of the largest, to four significant digits of it (so that round-off
    on a free direction reads 0)."""
    from .plots import force_unit
    scale, unit = force_unit(np.asarray(values, float))
    top = max((abs(v) for v in values), default=0.0) / scale
    decimals = max(0, 3 - int(math.floor(math.log10(top)))) if top > 0 else 0
    return [f"{round(v / scale, decimals) + 0.0:.{decimals}f} {unit}" for v in values]


def crack_maps(run: Run) -> str:
    from .figures import png_bytes
    from .render import load_view, run_scale, view_figure
    if not run.events:
        return "<p>No snapshot.</p>"
    scale = run_scale(run.out) if run.lat.dim == 3 else None
    picks, parts = [], []
    peak = run.marks.get("peak")
    if peak is not None:
        at = int(run.curve[peak, 0])
        ev = snapshot_before(run.events, at)
        if ev > at:
            parts.append(f"<p>No snapshot at or before the peak (event {at}); the first is at event "
                         f"{ev} (output.every sets the snapshots).</p>")
        elif ev < run.events[-1]:
            picks.append((f"at the peak (event {at})" if ev == at else
                          f"before the peak (snapshot at event {ev}; the peak is event {at})", ev))
    service = service_snapshot(run)
    if service is not None:
        picks.insert(0, service)
    picks.append((f"at the end (event {run.events[-1]})", run.events[-1]))
    for name, ev in picks:
        fig, _ = view_figure(load_view(run.out, ev, scale))
        parts.append(f"<h3>Cracks {html.escape(name)}</h3>" + png_tag(png_bytes(fig), f"cracks {name}"))
    return "\n".join(parts)


def service_snapshot(run: Run) -> tuple[str, int] | None:
    """(title, event) of the snapshot before the peak whose force is nearest the scene's
    ``output.service_force``; None without one (or without a snapshot before the peak)."""
    target = ((run.record or {}).get("output") or {}).get("service_force")
    peak = run.marks.get("peak")
    if not target or peak is None:
        return None
    force_at = dict(zip(run.curve[:, 0].astype(int).tolist(), run.curve[:, 3].tolist()))
    before = [e for e in run.events if e <= int(run.curve[peak, 0]) and e in force_at]
    if not before:
        return None
    ev = min(before, key=lambda e: (abs(force_at[e] - target), e))
    return (f"near the service load {force(target)} (snapshot at event {ev}, force {force(force_at[ev])})", ev)


def crack_table(run: Run) -> str:
    from .results import read_cracks
    rows = read_cracks(run.out)
    if not len(rows):
        return "<p>No crack.</p>"
    last = rows[rows[:, 0] == rows[:, 0].max()]
    order = np.argsort(-last[:, 3], kind="stable")[:CRACK_ROWS]
    d = run.lat.dim
    body = [(int(r[1]), int(r[2]), f"{r[3] * 1e4:.4g}", f"{r[4] * 1e3:.4g}", f"{r[5] * 1e3:.4g}",
             ", ".join(f"{x:.3g}" for x in r[6:6 + d]), ", ".join(f"{x:+.2f}" for x in r[9:9 + d]))
            for r in last[order]]
    head = ["crack (event of its first break)", "facets", "area (cm\u00b2)", "mean opening (mm)",
            "max opening (mm)", "centroid (m)", "normal"]
    note = (f"<p>The {len(body)} largest of {len(last)} cracks at event {int(last[0, 0])} "
            "(cracks.csv holds every snapshot).</p>")
    return note + table(body, head, "num")


def reaction_table(run: Run) -> str:
    from .forces import read_reactions
    path = run.out / "reactions.csv"
    if not path.is_file():
        return "<p>No reactions.csv in this run folder.</p>"
    try:
        rows = read_reactions(path)
    except (OSError, ValueError) as exc:
        raise TdemError(str(run.out), "OUT", f"damaged run files ({type(exc).__name__}: {exc})",
                        str(run.out)) from None
    if not rows:
        return "<p>No reaction recorded.</p>"
    events = sorted({r[0] for r in rows})
    peak = run.marks.get("peak")
    keep = {events[-1]} | ({snapshot_before(events, int(run.curve[peak, 0]))} if peak is not None else set())
    d = run.lat.dim
    shown = [r for r in rows if r[0] in keep]
    cells = force_cells([v for r in shown for v in r[5:5 + d]])
    body = [(r[0], r[2], r[3], r[4], *cells[k * d:(k + 1) * d]) for k, r in enumerate(shown)]
    return ("<p>The reaction of each support and load region (the force it applies to the "
            "specimen) at the snapshots of the crack maps; reactions.csv holds every snapshot.</p>" +
            table(body, ["event", "region", "role", "particles", *("F" + a for a in "xyz"[:d])], "num"))


# ----------------------------------------------------------------------------- hand values
def _flags(run: Run) -> dict:
    """The concrete's targets: the calibrate command's flags (E, nu, ft, fc, ...), else the
    scene's ``output.E_c`` and ``output.f_ct`` where it gives them."""
    src = (run.record or {}).get("concrete_source") or {}
    out = {}
    for k, v in (src.get("flags") or {}).items():
        try:
            out[k] = float(v)
        except ValueError:
            pass
    given = (run.record or {}).get("output") or {}
    for key, flag in (("E_c", "E"), ("f_ct", "ft")):
        if given.get(key) and flag not in out:
            out[flag] = float(given[key])
    return out


def _longitudinal(rec: dict, axis: int = 0, length: float = 0.0) -> list[dict]:
    """Straight bars along ``axis`` over at least half of ``length``."""
    bars = []
    for b in rec.get("rebars", []):
        pts = np.asarray(b["points"], float)
        span = np.ptp(pts, axis=0)
        if b.get("steel", True) and span[axis] > 0.5 * length and np.all(np.delete(span, axis) < 1e-9):
            bars.append(b)
    return bars


def _support_x(run: Run) -> list[float]:
    """Mean x of each support region that holds uy."""
    from .geometry import region_particles
    from .record import region_of
    xs = []
    for s in (run.record or {}).get("supports", []):
        if "uy" in s["fix"]:
            parts = region_particles(region_of(s["region"]), run.lat.points, run.lat.cell_index)
            xs.append(float(run.lat.points[parts, 0].mean()))
    return xs


def hand_values(run: Run) -> list[tuple[str, str, str, str]]:
    """(quantity, hand value, this run, formula) of the references that apply to the scene:
    a beam in bending with bars (flexural, cracking load, stiffness), a tie (transformed axial
    stiffness, cracking force), a strength test (its calibration targets)."""
    from . import references as ref
    from .scene import bar_area
    rec, c = run.record, run.curve
    if rec is None or not len(c):
        return []
    f, a, lat = _flags(run), rec["analysis"], run.lat
    size = run.hi - run.lo
    width = lat.thickness if lat.dim == 2 else float(size[2])
    out = []
    k0 = float(c[0, 3] / c[0, 2]) if c[0, 2] > 0 else None       # linear up to the first event
    crack = run.marks.get("first_cracking")
    if a["kind"] == "uniaxial":
        target = f.get("ft") if a["mode"] == "tension" else f.get("fc")
        s = run.summary
        if target:
            out.append(("strength", mpa(target), mpa(s["peak_stress"]), "the calibration target"))
        if "E" in f:
            out.append(("E", f"{f['E'] / 1e9:.4g} GPa", f"{s['E'] / 1e9:.4g} GPa", "the calibration target"))
        if "nu" in f:
            out.append(("\u03bd", num(f["nu"]), num(s["nu"]), "the calibration target"))
        return out
    if a["kind"] != "fracture":
        return out
    h = float(size[1])
    loads = rec.get("loads", [])
    down = any(k == "uy" and v < 0 for ld in loads for k, v in ld["displacement"])
    pull = any(k == "ux" and v > 0 for ld in loads for k, v in ld["displacement"])
    bars = _longitudinal(rec, 0, float(size[0]))
    e_s = bars[0]["E"] if bars else 200e9
    layers = tuple((float(np.asarray(b["points"])[0, 1] - run.lo[1]), bar_area(b["diameter"]))
                   for b in bars)
    xs = _support_x(run)
    if down and len(xs) >= 2 and bars:
        span = max(xs) - min(xs)
        tension = [b for b, (y, _) in zip(bars, layers) if y < h / 2]
        a_s = sum(bar_area(b["diameter"]) for b in tension)
        d = h - sum(bar_area(b["diameter"]) * (np.asarray(b["points"])[0, 1] - run.lo[1])
                    for b in tension) / a_s if a_s else None
        f_y = min((b["f_y"] for b in tension if b.get("f_y")), default=None)
        if f_y and "fc" in f and d:
            p = ref.flexural_load(a_s, f_y, d, width, f["fc"], span)
            out.append(("flexural load (bars yield)", force(p), force(run.summary["peak_force"]) + " (peak)",
                        f"4 A_s f_y (d - a/2) / L, a = A_s f_y / (0.85 f_c b); A_s = {a_s * 1e6:.4g} mm\u00b2, "
                        f"d = {d * 1e3:.4g} mm, b = {width * 1e3:.4g} mm, L = {span:.4g} m"))
        if "E" in f:
            sec = ref.Section(width, h, f["E"], f.get("nu", 0.2), e_s, layers)   # nu: shear term only
            if k0 and "nu" in f:
                out.append(("stiffness before cracking", f"{sec.stiffness(span) / 1e6:.4g} kN/mm",
                            f"{k0 / 1e6:.4g} kN/mm", "transformed section, bending L\u00b3/48EI and shear in series"))
            if "ft" in f and crack is not None:
                out.append(("cracking load", force(sec.cracking_load(span, f["ft"])),
                            force(c[crack, 3]) + " (first concrete beam broken)",
                            "4 f_t I_tr / (y_bottom L)"))
    elif pull and bars and "E" in f:
        a_c = h * width
        a_s = sum(bar_area(b["diameter"]) for b in bars)
        k = ref.transformed_axial_stiffness(f["E"], a_c, e_s, a_s, float(size[0]))
        if k0:
            out.append(("axial stiffness before cracking", f"{k / 1e6:.4g} kN/mm", f"{k0 / 1e6:.4g} kN/mm",
                        "(E_c A_c + (E_s - E_c) A_s) / L"))
        if "ft" in f and crack is not None:
            n = e_s / f["E"]
            out.append(("first cracking force", force(f["ft"] * (a_c + (n - 1) * a_s)), force(c[crack, 3]),
                        "f_t (A_c + (n - 1) A_s)"))
    return out


def hand_section(run: Run) -> str:
    rows = hand_values(run)
    if not rows:
        why = ("the scene's concrete was not calibrated (the references need its E, f_t or f_c)"
               if run.record is not None and not _flags(run) else "none of the references applies to this scene")
        return f"<p>No hand value: {why}.</p>"
    return table(rows, ["quantity", "hand value", "this run", "from"]) + \
        "<p>tdem.references; the concrete's E, \u03bd, f_t, f_c are its calibration targets.</p>"


# ----------------------------------------------------------------------------- the page
STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1.5em; color: #222; line-height: 1.4; }
h1 { font-size: 1.5em; } h2 { border-bottom: 1px solid #ccc; margin-top: 1.8em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.92em; }
td, th { border: 1px solid #ccc; padding: 3px 8px; text-align: left; vertical-align: top; }
th { background: #f3f3f3; } table.num td { text-align: right; }
img { max-width: 100%; border: 1px solid #eee; } code { background: #f5f5f5; padding: 0 3px; }
.warn { color: #a33; } .stop { font-size: 1.1em; }
"""


def page(run: Run) -> str:
    from .figures import png_bytes
    from .plots import curve_figure
    from .record import stop_words
    name = html.escape(str(run.summary.get("scene", run.out.name)))
    parts = [f"<h1>tdem report: {name}</h1>",
             f'<p class="stop">Stop: {html.escape(stop_words(run.summary, run.record))}.</p>',
             "<h2>Scene</h2>", table(scene_rows(run)),
             "<h2>Concrete</h2>", concrete_section(run),
             "<h2>Bars and plates</h2>", rebar_section(run),
             "<h2>Results</h2>", table(result_rows(run))]
    if len(run.curve):
        parts += ["<h2>Curve</h2>", png_tag(png_bytes(curve_figure(run.out)), "curve")]
    parts += ["<h2>Crack maps</h2>", crack_maps(run), "<h2>Cracks</h2>", crack_table(run),
              "<h2>Reactions</h2>", reaction_table(run), "<h2>Hand values</h2>", hand_section(run)]
    if (run.out / "renders" / "cracks_3d.html").is_file():
        parts.append('<p>Interactive 3D view of the cracks: <a href="renders/cracks_3d.html">'
                     "renders/cracks_3d.html</a> (beside this page in the run folder).</p>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>tdem report: {name}</title><style>{STYLE}</style></head><body>\n"
            + "\n".join(parts) + "\n</body></html>\n")


def _a_report(path: Path) -> bool:
    """Whether the file at ``path`` is a page this module wrote (its first bytes)."""
    head = io.file_head(path, 256)
    return head.startswith(b"<!DOCTYPE html>\n") and b"<title>tdem report: " in head


def write_report(out: Path, dest: Path | None = None) -> Path:
    """Write the report page of the finished run in ``out`` to ``dest`` (default
    OUT/report.html), atomically; returns its path. Not a finished run folder: TdemError."""
    out = Path(out)
    run = read_run(out)
    dest = Path(dest) if dest is not None else out / REPORT_NAME
    if dest.is_dir():
        raise TdemError("command line", "-o", "is a folder, give a file name", str(dest))
    if dest.suffix.lower() not in (".html", ".htm"):
        raise TdemError("command line", "-o", "must name an .html file", str(dest))
    if dest.exists() and not _a_report(dest):
        raise TdemError("command line", "-o", "exists and is not a tdem report: tdem replaces "
                        "only its own pages", str(dest))
    try:        # the page reads the run's files as tdem wrote them: other shapes are damage
        text = page(run)
    except (KeyError, ValueError, IndexError, AttributeError, TypeError) as exc:
        raise TdemError(str(out), "OUT", f"damaged run files ({type(exc).__name__}: {exc})",
                        str(out)) from None
    try:
        io.atomic_write(dest, text)
    except OSError as exc:
        raise TdemError(str(dest), "-o", f"cannot write the report ({exc.strerror or exc})", str(dest)) from None
    return dest


def main(argv: list[str] | None = None) -> int:
    """``tdem report OUT [-o FILE]``: prints the page's path; exit 2 with one line on bad input."""
    p = argparse.ArgumentParser(prog="tdem report", description=__doc__.splitlines()[0])
    p.add_argument("out", help="a finished run folder")
    p.add_argument("-o", "--output", help="the page (default OUT/report.html)")
    args = p.parse_args(argv)
    try:
        path = write_report(Path(args.out), Path(args.output) if args.output else None)
    except TdemError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
