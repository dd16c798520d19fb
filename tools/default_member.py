"""The default scene as a member: its peak against the hand value of its section, the moment
partition at the peak, and what the supports and the load do to it (two variants of the scene);
writes the "default" section of docs/validation.md and the README picture docs/default_cracks.png.

    .venv/bin/python tools/default_member.py            # about 1.5 min on 2 shared cores

The variants change one thing each: "clamped" holds uy on the whole bottom layer of each support
plate (a plate that cannot rotate), "flat load" drives the whole top layer of the load plate.
"""
from __future__ import annotations

import math
import shutil
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tdem import members, references  # noqa: E402
from tdem.backend import init_taichi  # noqa: E402
from tdem.run import prepare, run_scene  # noqa: E402
from tdem.scene import parse_scene  # noqa: E402

SCENE = ROOT / "tdem" / "scenes" / "default.toml"
B, D, SPAN, PLATE, F_C, F_Y = 0.1, 0.17, 0.96, 0.10, 39e6, 500e6   # the scene's header
A_S = math.pi * 0.010 ** 2 / 4
CUTS = (0.445, 0.5)                                      # just outside the load plate; mid-span


def variant(name: str) -> dict:
    """The shipped scene, or a variant run to 12 mm without the force-drop stop (a transient
    drop of a clamped beam would end it): "pins" (the scene's own supports and load),
    "clamped", "flat load"."""
    d = tomllib.loads(SCENE.read_text())
    if name != "default":
        d["analysis"].pop("stop_force_drop")
        d["analysis"]["stop_displacement"] = 0.012
    if name == "clamped":
        d["support"] = [{"region": {"box": [[0.0, 0.0], [0.04, 0.01]]}, "fix": ["ux", "uy"]},
                        {"region": {"box": [[0.96, 0.0], [1.0, 0.01]]}, "fix": ["uy"]}]
    elif name == "flat load":
        d["load"] = [{"region": {"box": [[0.45, 0.19], [0.55, 0.2]]}, "displacement": {"uy": -1e-4}}]
    return d


def run(name: str, tmp: Path) -> dict:
    sc = parse_scene(variant(name), SCENE)
    t = time.perf_counter()
    s = run_scene(sc, tmp / name.replace(" ", "-"))
    return {**s, "wall": time.perf_counter() - t}


def section(rows, parts, hand, hand_plate, cmd, wall) -> str:
    s = rows[0][1]
    head = ["scene", "events", "stop", "peak (kN)", "vs 4 M_y / L", "deflection at peak (mm)",
            "steel beams yielded", "wall (s)"]
    body = [[n, str(r["events"]), r["stop_reason"], f"{r['peak_force'] / 1e3:.2f}",
             f"{100 * (r['peak_force'] / hand - 1):+.1f} %", f"{1e3 * r['displacement_at_peak']:.2f}",
             str(r.get("steel_yielded", 0)), f"{r['wall']:.0f}"] for n, r in rows]
    cut = [[f"{p['x']:.3f}", f"{p['M']:.0f}", f"{p['T_s'] / 1e3:.2f}", f"{1e3 * p['z']:.1f}",
            f"{p['steel']:.3f}", f"{p['tension']:.3f}", f"{p['compression']:.3f}"] for p in parts]
    return f"""## Default scene: a reinforced beam that fails in flexure (issue 14)

`tdem/scenes/default.toml` (`tdem` with no argument): 1.0 x 0.2 m, 0.1 m thick, 100 x 20 cells,
the calibrated Mivelaz 2D concrete (`scenes/concrete/mivelaz_2d.toml`, f_c = 39 MPa), one phi 10
composite bar at d = 0.17 m with f_y = 500 MPa (no hardening), 6 mm stirrups every 100 mm
outside the load plate, bearing plates under the load (100 mm) and the supports (40 mm); the
load and the supports act on one particle at each plate's middle (pins, span 0.96 m).
Hand value (`tdem.references.flexural_load`): a = A_s f_y / (0.85 f_c b) = {1e3 * A_S * F_Y / (0.85 * F_C * B):.1f} mm,
M_y = A_s f_y (d - a/2), **P = 4 M_y / L = {hand / 1e3:.2f} kN**; with the moment taken at the
load plate's edges, P = 4 M_y / (L - c) = {hand_plate / 1e3:.2f} kN (c = 0.1 m).

{markdown(head, body)}

The shipped scene peaks at {s['peak_force'] / 1e3:.2f} kN ({100 * (s['peak_force'] / hand - 1):+.1f} % from 4 M_y / L,
{100 * (s['peak_force'] / hand_plate - 1):+.1f} % from 4 M_y / (L - c)) after a plateau: the bar first yields at 2.2 mm (29.0 kN; 1,272 of the 2,400 events are secant steps of the steel) and
the force stays within a few per cent of its peak until a crack cuts through the thin compression zone (its centroid {1e3 * (D - parts[1]['z']):.0f} mm below the top face at mid-span at the peak).
Moment at the peak event across two cuts (`tdem.members.moment_partition`: the moments that the
beams crossing the cut apply to the left part, about the centroid of the concrete compression;
shares of steel, of concrete beams in tension and in compression, bending and shear of the
beams included):

{markdown(["cut x (m)", "M (N m)", "steel force (kN)", "lever arm (mm)", "steel", "concrete in tension", "concrete in compression"], cut)}

**Where the excess comes from.** (1) Supports fixed on a whole plate layer clamp the ends: the
plate cannot rotate, the beam is partly built in: to 12 mm the same beam peaks
{100 * (rows[2][1]['peak_force'] / rows[1][1]['peak_force'] - 1):+.1f} % from the pinned one ("clamped" against "pins"); the
trial of the previous session (+27 to +29 %) had such supports, hence the pins. (2) Driving the
whole top layer of the load plate: {100 * (rows[3][1]['peak_force'] / rows[1][1]['peak_force'] - 1):+.1f} % ("flat load" against "pins"), but the
run ends `{rows[3][1]['stop_reason']}` (a small part holding loaded particles is cut off), hence the pinned load. (3) With pins the bar
carries A_s f_y = {A_S * F_Y / 1e3:.2f} kN at mid-span with a lever arm of {1e3 * parts[1]['z']:.0f} mm (d - a/2 = 164 mm), {100 * parts[1]['steel']:.0f} % of
the moment there; the rest is carried by concrete beams in tension above the crack tips
({100 * parts[0]['tension']:.0f} % at the plate's edge: the brittle lattice keeps f_t there, the hand value neglects concrete
in tension) and, within the load plate, by the stiff plate's own bending (the compression share
at mid-span, through end moments and shear of the plate's beams). Taking the moment at the
plate's edge, 4 M_y / (L - c), leaves the concrete in tension: {100 * (s['peak_force'] / hand_plate - 1):+.1f} %. The secant steel tolerance cannot add strength: a
secant step keeps the stress within 2 % below the bilinear curve.

Reproduce: `{cmd}` ({wall:.0f} s on 2 shared cores; the test `tests/test_members.py` pins the
stiffness, the hand value band, the bar's yield and the section's equilibrium).
"""


def markdown(head, body) -> str:
    return members.markdown_table(head, body)


def main() -> int:
    init_taichi("cpu")
    t0 = time.perf_counter()
    hand = references.flexural_load(A_S, F_Y, D, B, F_C, SPAN)
    hand_plate = references.flexural_load(A_S, F_Y, D, B, F_C, SPAN - PLATE)
    with tempfile.TemporaryDirectory() as tmp:
        rows = [(n, run(n, Path(tmp))) for n in ("default", "pins", "clamped", "flat load")]
        shutil.copyfile(Path(tmp) / "default" / "renders" / "cracks_final.png", ROOT / "docs" / "default_cracks.png")
    sc = parse_scene(variant("default"), SCENE)
    p = prepare(sc)
    pk = members.peak_state(p, sc.analysis.max_events, sc.analysis.stop_force_drop)
    parts = [members.moment_partition(p.lattice, p.model.ei, pk["peak"], x) for x in CUTS]
    text = section(rows, parts, hand, hand_plate, ".venv/bin/python tools/default_member.py", time.perf_counter() - t0)
    members.replace_section(ROOT / "docs" / "validation.md", text, "default")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
