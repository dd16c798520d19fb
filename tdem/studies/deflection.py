"""Where a 2D beam's mid-span deflection comes from, at one state of its event loop: the parts
that the plane sections' rotations, the chord strains along the bar and the top face, the
supports and the load point give, against the section values of tdem.references.Section.

Plain numpy on a prepared pipeline (tdem.run.prepare) and a displacement field u (N, 3); the
loop is stepped here (``run_beam``) so that the state at the bottom bar's first yield is the
event's own, not the nearest snapshot.
"""
from __future__ import annotations

import math

import numpy as np

from ..geometry import region_particles
from ..lattice import KIND_STEEL
from ..model import BeamState
from ..platens import predictor

GAUGE = 0.04          # m: the chord gauges' length (four 10 mm cells)
BAND = 0.02           # m: a broken beam "along the bar" has its facet centroid this near the bar
STIRRUP = 0.015       # m: the column intervals this near a vertical bar's x count as "at a stirrup"


def _integral(x, y, a: float, b: float, n: int = 4001) -> float:
    """Trapezoidal integral over [a, b] of y(x) interpolated linearly (x increasing)."""
    t = np.linspace(a, b, n)
    v = np.interp(t, x, y)
    return float(np.sum((v[1:] + v[:-1]) / 2 * np.diff(t)))


def beam_points(pipe) -> dict:
    """x of the first two supports' particles and of the first load's (m), and the particles of
    each: {"x_sup": (x0, x1), "x_load", "sup": [..], "load"}."""
    sc, lat = pipe.scene, pipe.lattice
    sup = [region_particles(s.region, lat.points, lat.cell_index) for s in sc.supports[:2]]
    load = region_particles(sc.loads[0].region, lat.points, lat.cell_index)
    x_sup = tuple(sorted(float(lat.points[p, 0].mean()) for p in sup))
    return {"x_sup": x_sup, "x_load": float(lat.points[load, 0].mean()), "sup": sup, "load": load}


def run_beam(pipe, stop_drop: float, stop_displacement: float, max_events: int) -> dict:
    """Step a beam's event loop to its stop (the force below ``stop_drop`` x the peak, the
    displacement past ``stop_displacement``, ``max_events``, a split, or nothing left to
    break), keeping the first event (force, displacement), the state at the first secant step
    of a steel beam along x below mid-height ("yield": event, force, displacement, u =
    lambda u1, the beams alive before it; None if none), the peak (force, displacement) and the
    stop's name."""
    lat = pipe.lattice
    h = pipe.scene.geometry.box[1]
    pred = predictor(pipe.model, pipe.dofmap, pipe.scene.analysis, str(pipe.scene.path))
    bottom = (lat.beam_kind == KIND_STEEL) & (np.abs(lat.beam_normal[:, 0]) > 0.9) & \
        (lat.beam_centroid[:, 1] < h / 2)
    first = yielded = first_u = at_peak = None
    peak, u_peak, stop = 0.0, 0.0, "max_events"
    while pred.state.events < max_events:
        alive = pred.state.beam_state != BeamState.BROKEN
        ea, ei = pred.state.ea.copy(), pred.state.ei.copy()
        try:
            ev = pred.step()
        except StopIteration:
            stop = "no breakable beam"
            break
        if first is None:
            first = (ev.force, ev.displacement)
            first_u = ev.load_factor * ev.u1
        if ev.force > peak:
            peak, u_peak = ev.force, ev.displacement
            at_peak = {"u": ev.load_factor * ev.u1, "alive": alive, "ea": ea, "ei": ei}
        if yielded is None and ev.kind == "steel" and bottom[ev.beam]:
            yielded = {"event": ev.index, "force": ev.force, "displacement": ev.displacement,
                       "u": ev.load_factor * ev.u1, "alive": alive}
        if ev.disconnected:
            stop = "disconnected"
            break
        if ev.force < stop_drop * peak:
            stop = "force_drop"
            break
        if ev.displacement >= stop_displacement:
            stop = "displacement"
            break
    return {"first": first, "first_u": first_u, "yield": yielded, "peak": peak, "u_peak": u_peak, "stop": stop,
            "events": pred.state.events, "at_peak": at_peak}


def open_section(pipe, state: dict, x_range: tuple[float, float], step: float = 0.004) -> dict:
    """The vertical cut of least concrete tension between x_range (m), every ``step``, at a state
    {"u", "alive", "ea", "ei"} (the stiffnesses the state's u was solved with): "x" (m), and of
    the intact beams crossing it (bond links left out: they join a bar to its own cell) "steel"
    (N), the axial force of the steel beams along x, "tension" (N), the sum of the concrete
    beams' axial forces in tension, and "moment" (N m) about the bar's height of all of them, the
    section's bending moment (tdem.metrics.section_moments)."""
    from .. import metrics
    from ..lattice import KIND_BOND
    lat, u = pipe.lattice, state["u"]
    y_bar = float(pipe.scene.rebars[0].points[0][1])
    best = None
    for x in np.arange(x_range[0], x_range[1] + 1e-12, step):
        cut = metrics.cut_beams(lat, float(x), state["alive"])
        cut = cut[lat.beam_kind[cut] != KIND_BOND]
        n = metrics.axial_forces(lat, state["ea"], u, cut)
        steel = lat.beam_kind[cut] == KIND_STEEL
        along = steel & (np.abs(lat.beam_normal[cut, 0]) > 0.9)
        tension = float(n[~steel & (n > 0)].sum())
        if best is None or tension < best["tension"]:
            m = metrics.section_moments(lat, state["ea"], state["ei"], u, cut, (float(x), y_bar))
            best = {"x": float(x), "steel": float(n[along].sum()), "tension": tension, "moment": float(m.sum())}
    return best


def _columns(lat) -> list[np.ndarray]:
    """The concrete particles (not on a bar, no steel node) of each grid column along x."""
    col = lat.cell_index[:, 0]
    conc = lat.particle_bar < 0
    return [np.flatnonzero(conc & (col == k)) for k in np.unique(col[conc])]


def _chord(lat, u, mask, x_sup, gauge: float):
    """Mean strain along x of the particles ``mask`` over gauges of length ``gauge`` between
    the supports: (gauge centres (m), strains, the particles' mean y (m)). The gauge points are
    the mean (x, ux) of the particles within a quarter cell of each gauge mark."""
    tol = 0.6 * float(lat.spacing[0])
    marks = np.arange(x_sup[0], x_sup[1] + 1e-12, gauge)
    xs, ux = [], []
    for m in marks:
        s = mask & (np.abs(lat.points[:, 0] - m) < tol)
        if s.any():
            xs.append(lat.points[s, 0].mean())
            ux.append(u[s, 0].mean())
    xs, ux = np.array(xs), np.array(ux)
    return 0.5 * (xs[1:] + xs[:-1]), np.diff(ux) / np.diff(xs), float(lat.points[mask, 1].mean())


def decompose(pipe, u: np.ndarray, force: float, section, f_ct: float, alive=None,
              gauge: float = GAUGE) -> dict:
    """The mid-span deflection of a simply supported 2D beam under its central load, by parts
    (m; deflections downward positive), at the state u (N, 3) under ``force`` (N):

    - "total": the load particles' imposed displacement; "bottom", "top": the bottom and top
      grid rows at the load's x relative to the chord between the same rows at the supports'
      x (the deflection relative to the supports); "support_settlement": the mean downward
      displacement of the support particles; "indentation": total - top;
    - "bending": the plane sections' rotations (per grid column the least-squares slope of u_x
      against y over its concrete particles) integrated from each support to the load, mean
      of the two halves; "rest" = total - bending: shear, sliding and local deformation, and
      of it (per interval between neighbouring columns, the slope of their mean deflection
      less their mean rotation, times the interval, summed between the supports and halved)
      "rest_at_stirrups", within STIRRUP of a vertical bar, and "rest_elsewhere";
      "stirrup_length_share": the share of the span those intervals cover;
    - "chord": the moment-area integral of the curvature (eps_bar - eps_top) / (y_top - y_bar)
      of the chords (mean u_x of the bar row's particles and of the top concrete row's, over
      ``gauge``; concrete particles, not steel nodes) with the influence line of the mid-span deflection;
    - "ec2", "ec2_bending": EC2 7.4.3 (zeta) at ``force`` over the supports' span, with and
      without its elastic shear term; "bare_bending": the cracked section without tension
      stiffening; "shear_elastic": the uncracked shear term (Section.ec2_deflection);
    - "eps_bar_shear_span": the mean bar-row strain between the supports and the load plate's
      edges over the cracked section's M (d - c) / (E_c I_II) there (the tension shift);
    - with ``alive``: "broken", the beams broken, and "broken_near_bar", those whose facet
      centroid is within BAND of the bottom bar's height.
    """
    sc, lat = pipe.scene, pipe.lattice
    pts = beam_points(pipe)
    x0, x1 = pts["x_sup"]
    xl = pts["x_load"]
    span = x1 - x0
    row = lat.cell_index[:, 1]
    conc = lat.particle_bar < 0
    top_row = int(row[conc & (lat.points[:, 0] < x0 + 0.1)].max())   # the top row beside the plate
    res = {"force": force, "span": span, "x_load": xl, "total": float(-u[pts["load"], 1].mean()),
           "support_settlement": float(np.mean([-u[p, 1].mean() for p in pts["sup"]]))}
    col = lat.cell_index[:, 0]
    for name, r in (("bottom", 0), ("top", top_row)):
        m = (row == r) & conc
        ks = np.unique(col[m])
        xs = np.array([lat.points[m & (col == k), 0].mean() for k in ks])
        uy = np.array([u[m & (col == k), 1].mean() for k in ks])
        at = lambda x: float(np.interp(x, xs, uy))  # noqa: E731
        res[name] = -(at(xl) - (at(x0) * (x1 - xl) + at(x1) * (xl - x0)) / span)
    res["indentation"] = res["total"] - res["top"]
    groups = _columns(lat)
    xc = np.array([lat.points[g, 0].mean() for g in groups])
    slope = np.array([np.polyfit(lat.points[g, 1], u[g, 0], 1)[0] for g in groups])
    left, right = _integral(xc, slope, x0, xl), -_integral(xc, slope, xl, x1)
    res["bending"], res["bending_halves"] = 0.5 * (left + right), (left, right)
    res["rest"] = res["total"] - res["bending"]
    # where the rest lies: the columns' deflection slope against their rotation, summed over the
    # intervals between neighbouring columns, those within STIRRUP of a vertical bar and the others
    w = np.array([-u[g, 1].mean() for g in groups])
    xm, dx = 0.5 * (xc[1:] + xc[:-1]), np.diff(xc)
    gamma = (np.diff(w) / dx - 0.5 * (slope[1:] + slope[:-1])) * dx * np.where(xm < xl, 1.0, -1.0)
    inside = (xm > x0) & (xm < x1)
    xs_v = [float(b.points[0][0]) for b in sc.rebars
            if np.allclose(np.asarray(b.points)[:, 0], b.points[0][0])]
    near = np.zeros(len(xm), bool)
    for xv in xs_v:
        near |= np.abs(xm - xv) <= STIRRUP
    res["rest_at_stirrups"] = 0.5 * float(np.sum(gamma[inside & near]))
    res["rest_elsewhere"] = 0.5 * float(np.sum(gamma[inside & ~near]))
    res["stirrup_length_share"] = float(np.sum(dx[inside & near]) / np.sum(dx[inside]))
    bar = sc.rebars[0]
    y_bar = float(bar.points[0][1])
    on_bar = (lat.particle_bar == 0) & (np.abs(lat.points[:, 1] - y_bar) < 1e-9)
    if np.any(on_bar & (lat.particle_volume > 0)):      # the bar particles (an embedded bar: its steel nodes)
        on_bar &= lat.particle_volume > 0
    xb, eb, yb = _chord(lat, u, on_bar, (x0, x1), gauge)
    xt, et, yt = _chord(lat, u, (row == top_row) & conc, (x0, x1), gauge)
    kappa = (eb - np.interp(xb, xt, et)) / (yt - yb)
    arm = np.where(xb < xl, (xb - x0) * (x1 - xl), (x1 - xb) * (xl - x0)) / span
    res["chord"] = _integral(xb, kappa * arm, x0, x1)
    res["ec2"] = section.ec2_deflection(span, force, f_ct, 1.0)
    res["shear_elastic"] = force * section.flexibility(span)[1]
    res["ec2_bending"] = res["ec2"] - res["shear_elastic"]
    res["bare_bending"] = section.ec2_deflection(span, force, f_ct, 0.0) - res["shear_elastic"]
    c, i2 = section.cracked()
    d = section.h - y_bar
    plate = [p for p in sc.plates if _box_contains(p.region, xl, section.h)]
    half = 0.5 * (_box_width(plate[0].region) if plate else 0.0)
    shear = ((xb > x0) & (xb < xl - half)) | ((xb > xl + half) & (xb < x1))
    moment = np.where(xb < xl, force / 2 * (xb - x0), force / 2 * (x1 - xb))
    eps_ii = moment * (d - c) / (section.e_c * i2)
    res["eps_bar_shear_span"] = float(eb[shear].mean() / eps_ii[shear].mean()) if shear.any() else math.nan
    res["c_II"], res["I_II"], res["I_I"] = c, i2, section.inertia
    res["M_cr"] = f_ct * section.inertia / section.centroid
    if alive is not None:
        broken = ~alive
        res["broken"] = int(broken.sum())
        res["broken_near_bar"] = int(np.sum(broken & (np.abs(lat.beam_centroid[:, 1] - y_bar) < BAND)))
    return res


def _box_contains(region, x: float, y: float) -> bool:
    """A box region spanning x and reaching the top face y (a load plate)."""
    if region.kind != "box":
        return False
    return bool(region.lo[0] <= x <= region.hi[0] and region.hi[1] >= y - 1e-9)


def _box_width(region) -> float:
    return float(region.hi[0] - region.lo[0])
