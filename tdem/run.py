"""Scene -> outputs: builds the pipeline, drives the event loop, writes results and checkpoints."""
from __future__ import annotations

import logging
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import io
from .assembly import DofMap, check_supports, scene_dofmap
from .beams import breaking_index
from .cracks import crack_table, cracks_csv
from .errors import TdemError
from .geometry import Solid, make_solid
from .lattice import BeamKind, Lattice, build_lattice
from .model import Model, build_model
from .prediction import BROKEN, Predictor
from .scene import Scene

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Pipeline:
    scene: Scene
    solid: Solid
    lattice: Lattice
    model: Model
    dofmap: DofMap | None


def prepare(scene: Scene) -> Pipeline:
    """Every stage up to the event state; raises TdemError on any bad input (nothing written)."""
    solid = make_solid(scene)
    lat = build_lattice(scene.lattice, solid, scene.rebars, seed=scene.seed,
                        thickness=scene.geometry.thickness, file=scene.path)
    model = build_model(lat, scene.concrete, scene.rebars)
    dofmap = None
    if scene.analysis.kind == "fracture":
        dofmap = scene_dofmap(scene, lat)
        check_supports(scene, lat, dofmap)
    return Pipeline(scene, solid, lat, model, dofmap)


def default_out(scene: Scene) -> Path:
    return Path("out") / scene.name


def run_scene(scene: Scene, out: Path, resume: bool = False, max_events: int | None = None,
              arch: str = "cpu") -> dict:
    """Run a scene into ``out``; returns the summary written to out/summary.json."""
    out = Path(out)
    if resume and not (out / "checkpoint.npz").is_file():
        raise TdemError(str(out), "--resume", "no checkpoint.npz in the output folder", str(out))
    t0 = time.perf_counter()
    pipe = prepare(scene)
    if scene.analysis.kind == "homogenize":
        from .homogenize import homogenize
        result = homogenize(pipe.model, pipe.solid)
        summary = _base_summary(pipe, arch) | {"events": 0, "stop_reason": "homogenized",
                                               "wall_seconds": time.perf_counter() - t0} | result
        out.mkdir(parents=True, exist_ok=True)
        io.write_json(out / "summary.json", summary)
        return summary
    return FractureRun(pipe, out, arch, max_events).run(resume, t0)


def _base_summary(pipe: Pipeline, arch: str) -> dict:
    lat = pipe.lattice
    nd = pipe.model.dofs_per_particle
    return {"scene": pipe.scene.name, "dim": lat.dim, "seed": pipe.scene.seed, "arch": arch,
            "particles": lat.particle_count, "beams": lat.beam_count,
            "dofs": lat.particle_count * nd,
            "free_dofs": int(len(pipe.dofmap.free)) if pipe.dofmap is not None else lat.particle_count * nd,
            "steel_beams": int(np.sum(lat.beam_kind == BeamKind.STEEL)),
            "interface_beams": int(np.sum(lat.beam_kind == BeamKind.INTERFACE))}


def _progress(total: int):
    quiet = os.environ.get("CI") or not sys.stderr.isatty()
    if quiet:
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit="ev", dynamic_ncols=True, file=sys.stderr)


class FractureRun:
    """One fracture run: the Predictor plus records, snapshots, checkpoints and stop rules."""

    def __init__(self, pipe: Pipeline, out: Path, arch: str, max_events: int | None):
        self.pipe, self.out, self.arch = pipe, Path(out), arch
        a = pipe.scene.analysis
        self.max_events = max_events if max_events is not None else a.max_events
        self.rows: list[list[float]] = []
        self.broken_event = np.full(pipe.lattice.beam_count, -1, dtype=np.int64)
        self.snapshots: list[int] = []
        self.crack_rows: list[np.ndarray] = []
        self.final: tuple[int, np.ndarray] | None = None     # a last, non-periodic snapshot
        self.peak = (0.0, 0.0)
        self.loop_seconds = 0.0
        self.stop_reason = "max_events"

    def run(self, resume: bool, t0: float) -> dict:
        scene, a = self.pipe.scene, self.pipe.scene.analysis
        pred = Predictor(self.pipe.model, self.pipe.dofmap, a, str(scene.path))
        if resume:
            self._restore(pred)
        else:
            if self.out.exists():
                for stale in ("snapshots", "renders", "vtu"):
                    shutil.rmtree(self.out / stale, ignore_errors=True)
            self.out.mkdir(parents=True, exist_ok=True)
            io.save_lattice(self.out / "lattice.npz", self.pipe.lattice,
                            [b.points for b in scene.rebars], self.pipe.solid.lo, self.pipe.solid.hi)
        bar = _progress(self.max_events)
        if bar is not None:
            bar.update(pred.events)
        done = self._stopped(pred)
        t_loop = time.perf_counter()
        while not done:
            try:
                ev = pred.step()
            except StopIteration:
                self.stop_reason = "no_breakable_beam"
                break
            self._record(ev)
            done = self._stopped(pred, ev)
            periodic = ev.index % scene.output.every == 0
            if done or periodic:
                self._snapshot(pred, ev, periodic)
                self.loop_seconds += time.perf_counter() - t_loop
                t_loop = time.perf_counter()
                self._checkpoint(pred)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(lam=f"{ev.load_factor:.4g}", F=f"{ev.force:.4g}", refresh=False)
        self.loop_seconds += time.perf_counter() - t_loop
        if bar is not None:
            bar.close()
        summary = self._summary(pred, time.perf_counter() - t0)
        self._finish(summary)
        return summary

    # -------------------------------------------------------------- records and stop rules
    def _record(self, ev) -> None:
        self.rows.append([ev.index, ev.load_factor, ev.displacement, ev.force, ev.beam])
        if not ev.disconnected:
            self.broken_event[ev.beams] = ev.index
        else:
            self.broken_event[ev.beams[:-1]] = ev.index
        if ev.force > self.peak[0]:
            self.peak = (ev.force, ev.displacement)

    def _stopped(self, pred, ev=None) -> bool:
        a = self.pipe.scene.analysis
        if ev is not None and ev.disconnected:
            self.stop_reason = "disconnected"
            return True
        if ev is not None and a.stop_force_drop is not None and ev.force < a.stop_force_drop * self.peak[0]:
            self.stop_reason = "force_drop"
            return True
        if ev is not None and a.stop_displacement is not None and ev.displacement >= a.stop_displacement:
            self.stop_reason = "displacement"
            return True
        if self.stop_reason in ("disconnected", "force_drop", "displacement", "no_breakable_beam"):
            return True
        if pred.events >= self.max_events:
            self.stop_reason = "max_events"
            return True
        return False

    # -------------------------------------------------------------- snapshots
    def _snapshot(self, pred, ev, periodic: bool) -> None:
        """Snapshot files at a recorded point. Only periodic ones enter the checkpointed history,
        so that a run stopped early and resumed lists the same snapshots as one never stopped."""
        lat = self.pipe.lattice
        state = pred.beam_state.copy()
        before = (self.broken_event > 0) & (self.broken_event < ev.index)
        state[(state == BROKEN) & ~before] = 0
        broken = np.flatnonzero(before)
        u = ev.load_factor * ev.u1
        rows, ids, opening = crack_table(lat, u, broken, self.broken_event, ev.index)
        if periodic:
            self.crack_rows.append(rows)
            self.snapshots.append(ev.index)
            self.final = None
        else:
            self.final = (ev.index, rows)
        tag = f"{ev.index:07d}"
        io.write_npz(self.out / "snapshots" / f"snapshot_{tag}.npz", event=ev.index,
                     load_factor=ev.load_factor, u1=ev.u1, beam_state=state,
                     broken_event=self.broken_event, pinned=pred.pinned)
        if self.pipe.scene.output.vtu:
            eps, dth = ev.eps * ev.load_factor, ev.dth * ev.load_factor
            p = breaking_index(eps, dth, self.pipe.model.inv_eps_cr, self.pipe.model.inv_theta_cr)
            io.write_vtu_particles(self.out / "vtu" / f"particles_{tag}.vtu", lat, u, state, p)
            io.write_vtu_cracks(self.out / "vtu" / f"cracks_{tag}.vtu", lat, broken, opening, ids)
            entries = []
            for k in self._snapshot_events():
                entries += [(k, 0, f"vtu/particles_{k:07d}.vtu"), (k, 1, f"vtu/cracks_{k:07d}.vtu")]
            io.write_pvd(self.out / "tdem.pvd", entries)

    def _snapshot_events(self) -> list[int]:
        return self.snapshots + ([self.final[0]] if self.final else [])

    def _drop_stale_snapshots(self) -> None:
        keep = {f"{k:07d}" for k in self.snapshots}
        for folder, pattern in (("snapshots", "snapshot_*.npz"), ("vtu", "*.vtu")):
            for f in (self.out / folder).glob(pattern):
                if f.stem.rsplit("_", 1)[-1] not in keep:
                    f.unlink()

    # -------------------------------------------------------------- checkpoints
    def _checkpoint(self, pred) -> None:
        io.atomic_write(self.out / "curve.csv", io.curve_text(np.array(self.rows).reshape(-1, 5)))
        io.write_npz(
            self.out / "checkpoint.npz", digest=self.pipe.scene.digest, **pred.checkpoint(),
            rows=np.array(self.rows, dtype=np.float64).reshape(-1, 5), broken_event=self.broken_event,
            stats=np.array([pred.max_residual, pred.residual_floor, self.peak[0], self.peak[1],
                            self.loop_seconds]),
            snapshots=np.array(self.snapshots, dtype=np.int64),
            crack_rows=np.concatenate(self.crack_rows) if self.crack_rows else np.zeros((0, 12)))

    def _restore(self, pred) -> None:
        ck = io.read_npz(self.out / "checkpoint.npz")
        if str(ck["digest"]) != self.pipe.scene.digest:
            raise TdemError(str(self.out), "--resume", "the checkpoint belongs to another scene "
                            "(the scene file changed)", str(self.out / "checkpoint.npz"))
        self.rows = ck["rows"].tolist()
        self.broken_event = ck["broken_event"].copy()
        self.snapshots = ck["snapshots"].tolist()
        self.crack_rows = [ck["crack_rows"]]
        self._drop_stale_snapshots()
        _, _, peak_f, peak_d, self.loop_seconds = ck["stats"].tolist()
        self.peak = (peak_f, peak_d)
        pred.restore(ck)
        last = self.rows[-1] if self.rows else None
        if last is not None and pred.events >= self.max_events:
            self.stop_reason = "max_events"

    # -------------------------------------------------------------- final files
    def _summary(self, pred, wall: float) -> dict:
        s = _base_summary(self.pipe, self.arch)
        broken = int(np.sum(self.broken_event > 0))
        s.update({"events": pred.events, "broken_beams": broken, "stop_reason": self.stop_reason,
                  "peak_force": self.peak[0], "displacement_at_peak": self.peak[1],
                  "max_residual": pred.max_residual, "refactorizations": pred.refactorizations,
                  "residual_tol": self.pipe.scene.analysis.residual_tol,
                  "residual_floor": pred.residual_floor,
                  "fragments": len(pred.pins), "criterion": self.pipe.scene.analysis.criterion,
                  "batch_tolerance": self.pipe.scene.analysis.batch_tolerance,
                  "wall_seconds": wall,
                  "seconds_per_event": self.loop_seconds / pred.events if pred.events else 0.0,
                  "timers": dict(sorted(pred.timers.items()))})
        return s

    def _finish(self, summary: dict) -> None:
        io.atomic_write(self.out / "curve.csv", io.curve_text(np.array(self.rows).reshape(-1, 5)))
        rows = self.crack_rows + ([self.final[1]] if self.final else [])
        rows = np.concatenate(rows) if rows else np.zeros((0, 12))
        io.atomic_write(self.out / "cracks.csv", cracks_csv(rows))
        io.write_json(self.out / "summary.json", summary)
        if self.pipe.scene.output.render and self._snapshot_events():
            from .render import render_run
            render_run(self.out)


def replay(pred: Predictor, ops: list, pins: list[np.ndarray]) -> None:
    """Rebuild the factor of a checkpointed state bitwise (Predictor.replay)."""
    pred.replay(ops, pins)
