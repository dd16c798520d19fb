"""Scene variants for reference measurements, and what they measure: the member's concrete alone
(homogenized modulus, virtual tension strength), its elastic stiffness, its section for beam
theory; quieter or re-tuned copies of a scene. Each variant is a new frozen Scene (no mutation).
"""
from __future__ import annotations

import re
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..homogenize import uniaxial
from ..io import read_curve
from ..lattice import KIND_STEEL
from ..model import build_model
from ..prediction import Predictor
from ..references import Section
from ..run import prepare, run_scene
from ..scene import bar_area, parse_scene
from ..geometry import region_particles


CONCRETE = {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1.2e-4, "theta_cr": 8.0e-4}


def plate(cells=(16, 8), randomness=1.0, seed=1, **analysis) -> dict:
    """A 2D plate in uniaxial tension (x), as a scene dict."""
    return {
        "name": "plate", "dim": 2, "seed": seed,
        "geometry": {"box": [0.2, 0.1], "thickness": 0.1},
        "lattice": {"cells": list(cells), "randomness": randomness},
        "concrete": dict(CONCRETE),
        "support": [{"region": "x_min", "fix": ["ux"]},
                    {"region": {"point": [0.0, 0.0]}, "fix": ["uy"]}],
        "load": [{"region": "x_max", "displacement": {"ux": 1e-5}}],
        "analysis": {"max_events": 200, **analysis},
        "output": {"every": 10, "vtu": False, "render": False},
    }


def bar3d(cells=(10, 3, 3), **analysis) -> dict:
    """A 3D prism in tension along x."""
    return {
        "name": "bar3d", "dim": 3, "seed": 2,
        "geometry": {"box": [0.3, 0.1, 0.1]},
        "lattice": {"cells": list(cells)},
        "concrete": dict(CONCRETE),
        "support": [{"region": "x_min", "fix": ["ux"]},
                    {"region": {"point": [0.0, 0.0, 0.0]}, "fix": ["uy", "uz", "rx", "ry", "rz"]}],
        "load": [{"region": "x_max", "displacement": {"ux": 1e-5}}],
        "analysis": {"max_events": 100, **analysis},
        "output": {"every": 10, "vtu": False, "render": False},
    }



def scene_data(path: Path) -> dict:
    return tomllib.loads(Path(path).read_text())


def snapshot_variant(src: Path, dst: Path, every: int) -> Path:
    """Write ``dst``: the scene file ``src`` with snapshots every ``every`` events and no VTU or
    renders (the same physics, so the same curve), unless ``dst`` already holds exactly that."""
    from ..io import scene_toml
    d = tomllib.loads(Path(src).read_text())
    d["output"] = {"every": every, "vtu": False, "render": False}
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    text = scene_toml(d)
    if not dst.is_file() or dst.read_text() != text:
        dst.write_text(text)
    return dst


def parse(data: dict, path: Path, digest: str = "structural"):
    """A scene from its TOML data (a variant of the scene file ``path``)."""
    return parse_scene(data, Path(path), digest=digest)


def plain_variant(path: Path, box=None, cells=None, kind="homogenize", rebars=False):
    """The scene's concrete (E_b, alpha, eps_cr, theta_cr, lattice statistics) without bars, on
    its own box or another one, for homogenization or a virtual tension test along x."""
    d = scene_data(path)
    if not rebars:
        d.pop("rebar", None)
    if box is not None:
        d["geometry"]["box"] = list(box)
    if cells is not None:
        d["lattice"]["cells"] = list(cells)
    if kind == "keep":                   # the scene's own supports and load, bars removed
        pass
    elif kind == "homogenize":
        d.pop("support", None)
        d.pop("load", None)
        d["analysis"] = {"kind": "homogenize"}
    else:
        dim_zero = [0.0, 0.0, 0.0]
        d["support"] = [{"region": "x_min", "fix": ["ux"]},
                        {"region": {"point": dim_zero}, "fix": ["uy", "uz", "rx", "ry", "rz"]}]
        d["load"] = [{"region": "x_max", "displacement": {"ux": 1e-5}}]
        d["analysis"] = {"max_events": 3000, "stop_force_drop": 0.5}
        d["output"] = {"every": 100000, "vtu": False, "render": False}
        d["name"] = d["name"] + "-plain-tension"
    return parse(d, path)


def remeshed_variant(path: Path):
    """The scene's homogenize variant with its bar nuclei moved but no steel (steel = false:
    the remeshing of docs/model.md, section 6, alone): the modulus of the member's own concrete
    lattice."""
    d = scene_data(path)
    for bar in d.get("rebar", []):
        bar["steel"] = False
        bar.pop("link", None)
    d.pop("support", None)
    d.pop("load", None)
    d["analysis"] = {"kind": "homogenize"}
    return parse(d, path)


def modulus_x(scene) -> tuple[float, float]:
    """(E_x, nu_x) of a homogenize scene: uniaxial tension along x only (tdem.homogenize)."""
    pipe = prepare(scene)
    return uniaxial(pipe.model, pipe.solid, 0)


def parallel_steel_modulus(scene) -> float:
    """Diagnostic, not the model: E_x of the scene's lattice if each steel beam kept the concrete
    beam of its facet in parallel (E_b A_f + E_s A_s, ...) instead of replacing it."""
    pipe = prepare(scene)
    m = pipe.model
    concrete = build_model(pipe.lattice, scene.concrete, ())
    steel = pipe.lattice.beam_kind == KIND_STEEL
    par = replace(m, ea=m.ea + np.where(steel, concrete.ea, 0.0),
                  ei=m.ei + np.where(steel, concrete.ei, 0.0),
                  gj=m.gj + np.where(steel, concrete.gj, 0.0))
    return uniaxial(par, pipe.solid, 0)[0]


def lattice_tensile_strength(path: Path, box, cells, out: Path) -> dict:
    """Virtual uniaxial tension (x) of a plain-concrete prism with the scene's lattice: peak and
    first-break stresses (Pa)."""
    scene = plain_variant(path, box=box, cells=cells, kind="fracture")
    summary = run_scene(scene, out, overwrite=True)
    curve = read_curve(out / "curve.csv")
    area = box[1] * box[2]
    return {"f_t": summary["peak_force"] / area, "first_break": curve[0, 3] / area,
            "box": list(box), "cells": list(cells), "events": summary["events"]}


def elastic_stiffness(scene) -> float:
    """Force / displacement at the first event of a fracture scene (the intact lattice)."""
    pipe = prepare(scene)
    a = scene.analysis
    pred = Predictor(pipe.model, pipe.dofmap, a, str(scene.path))
    ev = pred.step()
    return ev.force / ev.displacement


def steel_area(scene) -> float:
    return float(sum(bar_area(b.diameter) for b in scene.rebars))


def layer_length(lat) -> float:
    """Distance between the mean x of the first and last grid layers (the loaded length)."""
    layer = lat.cell_index[:, 0]
    return float(lat.points[layer == layer.max(), 0].mean() - lat.points[layer == layer.min(), 0].mean())


def support_span(scene, lat) -> float:
    """Distance between the mean x of the particles of the first two supports (m)."""
    xs = [lat.points[region_particles(s.region, lat.points, lat.cell_index), 0].mean()
          for s in scene.supports[:2]]
    return float(abs(xs[1] - xs[0]))


def horizontal_bars(scene) -> tuple:
    """The bar layers along x of a beam scene, ((y from the bottom face (m), total area (m^2)),
    ...) merged by height; bars that are not along x (stirrups) are left out."""
    layers: dict[float, float] = {}
    for bar in scene.rebars:
        p = np.asarray(bar.points, float)
        if np.allclose(p[:, 1:], p[0, 1:]):
            y = round(float(p[0, 1]), 9)
            layers[y] = layers.get(y, 0.0) + bar_area(bar.diameter)
    return tuple(sorted(layers.items()))


def beam_section(scene, e_c, nu_c) -> Section:
    """The transformed section of a 3D beam scene (b = box z, h = box y), its bar layers along x
    (``horizontal_bars``; stirrups left out)."""
    box = scene.geometry.box
    return Section(b=box[2], h=box[1], e_c=e_c, nu_c=nu_c, e_s=scene.rebars[0].E, bars=horizontal_bars(scene))


def quiet(scene):
    return replace(scene, output=replace(scene.output, vtu=False, render=False))


def knob(scene, **analysis):
    return replace(scene, analysis=replace(scene.analysis, **analysis))


def scale_load(scene, factor: float):
    loads = tuple(replace(ld, displacement=tuple((k, v * factor) for k, v in ld.displacement))
                  for ld in scene.loads)
    return replace(scene, loads=loads)



def bar_variant_file(src: Path, dst: Path, suffix: str, bar_line: str) -> Path:
    """A copy of scene file ``src`` at ``dst`` named ``<name>-<suffix>``, with ``bar_line`` (TOML,
    e.g. ``link = "parallel"``) added after the ``diameter`` line of every bar; written only when
    its text changes (a text edit, so the copy keeps the file's comments)."""
    text = Path(src).read_text()
    text = re.sub(r'^name = "([^"]+)"', rf'name = "\1-{suffix}"', text, count=1, flags=re.M)
    text = re.sub(r"^(diameter = .*)$", lambda m: f"{m.group(1)}\n{bar_line}", text, flags=re.M)
    Path(dst).parent.mkdir(parents=True, exist_ok=True)
    if not Path(dst).is_file() or Path(dst).read_text() != text:
        Path(dst).write_text(text)
    return Path(dst)
