"""Write the shipped Pera beam scenes as built: scenes/pera_beam.toml (the paper's 33 mm cells),
scenes/pera_beam_no_stirrups.toml (the same without stirrups) and scenes/pera_beam_member.toml
(50 mm cells, the size the validation runs over seeds use), and scenes/pera_beam_member_embedded.toml
(the same cells, every bar embedded: the stirrups closed loops around the bars, as built).

    .venv/bin/python tools/dev/pera_scenes.py

The beam as code_aster's documentation of SSNL119 draws it (V6.02.119, 2002 text, figure 1.1:
5.4 m long, 5.0 m between the supports, 0.5 x 0.2 m, 2 HA32 with their axes 44 mm above the
soffit and 44 mm from the sides, 2 HA8 at the top, HA8 stirrups every 100 mm) with the materials
of its command file (astest/ssnl119a.comm). The numbers are tdem.references.PERA_BEAM.
"""
from __future__ import annotations

from pathlib import Path

from tdem.references import PERA_BEAM

ROOT = Path(__file__).resolve().parents[2]

# tdem calibrate's C30/37 3D table (scenes/concrete/c30_3d.toml) mapped onto SSNL119's concrete:
# E_b x k, both thresholds x m (k = 1.12945, k m = 1.05441); the lattice's strengths do not
# depend on the cell size (docs/validation.md, "Fracture energy against the cell size")
CONCRETE = """[concrete]
E_b = 61324286506.17378
alpha = 0.42585640183544393
eps_cr = 9.040806285598077e-05
theta_cr = 0.015665371837042714
nu_b = 0.2
"""
STEEL = 'link = "composite"\nf_y = 400e6\nE_h = 3.28e9\n'


def header(kind: str, cells, stirrups: bool) -> str:
    b = PERA_BEAM
    h = cells[1]
    size = 1000 * b["height"] / h
    lines = [
        f"# {kind}",
        f"# The Pera beam as built: {b['length']} m long, {b['span']} m between the supports,",
        f"# {b['height']} x {b['width']} m, as code_aster's documentation of SSNL119 draws it (V6.02.119,",
        "# 2002 text, figure 1.1); the materials of its command file (astest/ssnl119a.comm): concrete",
        "# E = 37.272 GPa, nu = 0.2, f_t = 3.058 MPa, f_c = 40.96 MPa; steel E = 200 GPa,",
        "# f_y = 400 MPa, hardening 3.28 GPa (tdem.references.PERA_BEAM).",
        f"# {cells[0]} x {cells[1]} x {cells[2]} cells ({size:.1f} mm).",
        f"# Bars: 2 phi32 with their axes {1000 * b['bottom_y']:.0f} mm above the soffit and"
        f" {1000 * b['bottom_z']:.0f} mm from the sides (20 mm",
        "# cover + the phi8 stirrup + the half bar), 2 phi8 with their axes"
        f" {1000 * (b['height'] - b['top_y']):.0f} mm below the top face",
        f"# and {1000 * b['top_z']:.0f} mm from the sides (the command file's fibres); all yielding, \"composite\" links.",
    ]
    if stirrups:
        lines += [
            f"# Stirrups: HA8 every {1000 * b['stirrup_spacing']:.0f} mm along the whole beam, placed symmetrically about mid-span",
            "# outside the load plate; each pair of legs is one vertical bar of the same area",
            f"# (phi {1000 * b['stirrup_phi'] * 2 ** 0.5:.2f} mm) in a column of cells that no main bar crosses, from the bottom",
            "# bars' level to the top bars' level.",
        ]
    else:
        lines += ["# No stirrups (the beam as built without them)."]
    lines += [
        "# Supports and load act on steel bearing plates (one cell layer), as pins on one particle at each",
        "# plate's middle: the supports 0.2 m from the ends, the load at mid-span. The concrete: tdem",
        "# calibrate's C30/37 3D table (scenes/concrete/c30_3d.toml) mapped onto SSNL119's concrete by the",
        "# lattice's exact similarity (E_b x 1.12945, both thresholds x 0.93355).",
    ]
    return "\n".join(lines) + "\n"


def bar(p0, p1, phi: float, embedded: bool = False, *more) -> str:
    f = lambda p: "[" + ", ".join(f"{v:.6g}" for v in p) + "]"  # noqa: E731
    steel = STEEL.replace('"composite"', '"embedded"') if embedded else STEEL
    return f"[[rebar]]\npoints = [{', '.join(f(q) for q in (p0, p1, *more))}]\ndiameter = {phi:.6g}\n{steel}"


def closed_stirrup(x: float) -> str:
    """A closed HA8 stirrup at x: its centre line 20 mm of cover plus its half diameter inside
    every face, around the four bars."""
    b = PERA_BEAM
    c = 0.020 + b["stirrup_phi"] / 2
    H, W = b["height"], b["width"]
    corners = [(x, c, c), (x, H - c, c), (x, H - c, W - c), (x, c, W - c), (x, c, c)]
    return bar(corners[0], corners[1], b["stirrup_phi"], True, *corners[2:])


def stirrup_positions(cell: float) -> list[float]:
    """x of the stirrups: every spacing from mid-span outwards, at cell centres, outside the load
    plate and more than 50 mm from the ends."""
    b = PERA_BEAM
    mid, s = b["length"] / 2, b["stirrup_spacing"]
    first = (int(b["load_plate"] / 2 / cell + 1e-9) + 0.5) * cell     # the first cell centre past the plate
    xs, k = [], 0
    while mid - first - k * s >= 0.05:
        xs += [mid - first - k * s, mid + first + k * s]
        k += 1
    return sorted(round(x, 6) for x in xs)


def scene(name: str, kind: str, cells, stirrups: bool, stop: float, every: int, embedded: bool = False) -> str:
    b = PERA_BEAM
    L, H, W = b["length"], b["height"], b["width"]
    cx, cy = L / cells[0], H / cells[1]
    z_mid_cell = (int(W / 2 / (W / cells[2])) - 0.5) * (W / cells[2]) if cells[2] % 2 == 0 else W / 2
    if cells[2] % 2 == 1:
        raise SystemExit("an odd cell count across the width puts the stirrups on the bars' cells")
    head = header(kind, cells, stirrups)
    if embedded:
        head = head.replace('all yielding, "composite" links.', 'all yielding, embedded (link = "embedded":\n# no nucleus moved onto a bar, docs/model.md, "Embedded bars").')
        head = "\n".join(l for l in head.splitlines() if not l.startswith(("# outside the load plate", "# (phi ", "# bars' level"))
                          and not l.startswith("# Stirrups:")) + "\n"
        head = head.replace("# Supports and load", f"# Stirrups: closed HA8 loops every {1000 * PERA_BEAM['stirrup_spacing']:.0f} mm along the whole beam, placed symmetrically\n"
                            "# about mid-span, their centre lines 24 mm inside every face (20 mm cover, the half stirrup).\n# Supports and load")
    parts = [head, f'name = "{name}"\ndim = 3\nseed = 1\n',
             f"[geometry]\nbox = [{L}, {H}, {W}]\n", f"[lattice]\ncells = [{cells[0]}, {cells[1]}, {cells[2]}]\n",
             CONCRETE]
    for z in (b["bottom_z"], W - b["bottom_z"]):
        parts.append(bar((0.0, b["bottom_y"], z), (L, b["bottom_y"], z), 0.032, embedded))
    for z in (b["top_z"], W - b["top_z"]):
        parts.append(bar((0.0, b["top_y"], z), (L, b["top_y"], z), 0.008, embedded))
    if stirrups and embedded:
        s = b["stirrup_spacing"]
        xs = [round(L / 2 + sign * (s / 2 + k * s), 6) for k in range(int((L / 2 - s / 2) / s + 1e-9) + 1) for sign in (-1, 1)]
        parts.append(f"# stirrups: {len(xs)} closed loops every {s} m\n")
        for x in sorted(xs):
            parts.append(closed_stirrup(x))
    elif stirrups:
        xs = stirrup_positions(cx)
        parts.append(f"# stirrups: {len(xs)} of 2 phi8 legs every {b['stirrup_spacing']} m, one bar of equal area each\n")
        for x in xs:
            parts.append(bar((x, b["bottom_y"], z_mid_cell), (x, b["top_y"], z_mid_cell), b["stirrup_phi"] * 2 ** 0.5))
    a = b["support"]
    n_sup = max(1, round(b["support_plate"] / cx / 2))
    n_load = max(1, round(b["load_plate"] / cx / 2))
    box = lambda x0, x1, y0, y1: f"region = {{ box = [[{x0:.6g}, {y0:.6g}, 0.0], [{x1:.6g}, {y1:.6g}, {W}]] }}\n"  # noqa: E731
    parts.append("# bearing plates: one cell layer at each support, one at the top under the load\n")
    for x in (a, L - a):
        parts.append("[[plate]]\n" + box(x - n_sup * cx, x + n_sup * cx, 0.0, cy))
    parts.append("[[plate]]\n" + box(L / 2 - n_load * cx, L / 2 + n_load * cx, H - cy, H))
    parts.append("# pins in the middle of the width; the left one also holds ux and the rotation about the axis\n")
    parts.append(f'[[support]]\nregion = {{ point = [{a}, 0.0, {W / 2}] }}\nfix = ["ux", "uy", "uz", "rx"]\n')
    parts.append(f'[[support]]\nregion = {{ point = [{L - a:.6g}, 0.0, {W / 2}] }}\nfix = ["uy", "uz"]\n')
    parts.append("# the load: a downward displacement of the particle at the middle of the load plate's top\n")
    parts.append(f"[[load]]\nregion = {{ point = [{L / 2}, {H}, {W / 2}] }}\ndisplacement = {{ uy = -1.0e-4 }}\n")
    drop = 0.01 if stirrups else 0.15
    parts.append("# a deep snap-back tooth after a local shear crack is not the end of a beam with stirrups:\n"
                 "# only a drop to 1 % of the peak (a collapse) stops it early\n" if stirrups else
                 "# its peak, before the shear failure, is what is compared: a 15 % force-drop stop\n")
    parts.append(f"[analysis]\nmax_events = 120000\nstop_displacement = {stop}\nstop_force_drop = {drop}\n")
    parts.append(f"[output]\nevery = {every}\n")
    return "\n".join(parts)


def main() -> int:
    out = {
        "pera_beam": scene("pera-beam", "The Pera beam as built, the paper's cell size.", (162, 15, 6), True, 0.0275, 500),
        "pera_beam_no_stirrups": scene("pera-beam-no-stirrups", "The Pera beam as built without its stirrups.",
                                       (162, 15, 6), False, 0.0275, 500),
        "pera_beam_member": scene("pera-beam-member", "The Pera beam as built at 50 mm cells: the size the validation"
                                  " runs over seeds use (tools/validate/pera_member.py).", (108, 10, 4), True, 0.03, 200),
        "pera_beam_member_embedded": scene("pera-beam-member-embedded", "The Pera beam as built at 50 mm cells with"
                                           " embedded bars and closed stirrups (tools/validate/pera_member.py).",
                                           (108, 10, 4), True, 0.03, 200, embedded=True),
    }
    for stem, text in out.items():
        (ROOT / "scenes" / f"{stem}.toml").write_text(text)
        print(f"scenes/{stem}.toml")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
