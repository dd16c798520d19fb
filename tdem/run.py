"""Scene -> outputs: builds the pipeline, drives the event loop, writes results and checkpoints."""
from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import sys
import time
import types
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import taichi  # noqa: F401 - before scipy's modules (below): each of Taichi's kernel and func
#   decorators reads its caller's source through inspect, whose module lookup walks sys.modules

from . import checkpoint, forces, io, outdir, platens, record
from .assembly import DofMap, check_supports, scene_dofmap
from .beams import breaking_index
from .cracks import INTEGER_STAGE_COLUMNS, INTEGER_WIDTH_COLUMNS, STAGE_COLUMNS, WIDTH_COLUMNS, \
    crack_stage, crack_widths, cracks_csv, measures_csv, member_frame
from .cracks import crack_table
from .errors import NumericalError, TdemError
from .geometry import Solid, make_solid, region_particles
from .lattice import BeamKind, Lattice, build_lattice
from .material import DISPLACEMENT_LIMIT, ENVELOPE_WINDOW, UniaxialSetup, displacement_limit, \
    elastic_constants, envelope_fell, envelope_window, strength_summary, uniaxial_setup
from .model import Model, build_model
from .prediction import BROKEN, IllConditioned, Predictor
from .results import read_summary
from .scene import Scene, bar_area
from .writer import OrderedWriter

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Pipeline:
    scene: Scene
    solid: Solid
    lattice: Lattice
    model: Model
    dofmap: DofMap | None
    uniaxial: UniaxialSetup | None = None


def prepare(scene: Scene) -> Pipeline:
    """Every stage up to the event state; raises TdemError on any bad input (nothing written)."""
    solid = make_solid(scene)
    lat = build_lattice(scene.lattice, solid, scene.rebars, seed=scene.seed,
                        thickness=scene.geometry.thickness, file=scene.path)
    model = build_model(lat, scene.concrete, scene.rebars, scene.plates, str(scene.path),
                        _chain_beta(scene, solid, lat))
    dofmap = setup = None
    a = scene.analysis
    if a.kind == "fracture":
        dofmap = scene_dofmap(scene, lat)
        check_supports(scene, lat, dofmap)
    elif a.kind == "uniaxial":
        setup = uniaxial_setup(model, solid, a.axis, a.mode, a.platens)
        dofmap = setup.dofmap
    return Pipeline(scene, solid, lat, model, dofmap, setup)


def _chain_beta(scene: Scene, solid: Solid, lat: Lattice) -> float:
    """The remeshing correction of link = "composite" bars (homogenize.remeshing_beta), along
    the axis the composite bars run along most; 1 without such bars."""
    from dataclasses import replace
    from .homogenize import remeshing_beta
    from .model import composite_chain_links
    bars = [b for b, bar in enumerate(scene.rebars) if bar.link == "composite"]
    if not bars:
        return 1.0
    run = sum(np.abs(np.diff(scene.rebars[b].points, axis=0)).sum(axis=0) for b in bars)
    file = str(scene.path)
    plain_lat = build_lattice(scene.lattice, solid, (), seed=scene.seed,
                              thickness=scene.geometry.thickness, file=file)
    plain = build_model(plain_lat, scene.concrete, file=file)
    as_parallel = tuple(replace(bar, link="parallel") if bar.link == "composite" else bar
                        for bar in scene.rebars)            # the chain links uncorrected
    reinforced = build_model(lat, scene.concrete, as_parallel, file=file)
    chain = np.any([composite_chain_links(lat, b) for b in bars], axis=0)
    axis = int(np.argmax(run))
    try:        # (a layer of one particle's span, a sliver of an outline: its nu is not used)
        with np.errstate(invalid="ignore", divide="ignore"):
            return remeshing_beta(plain, solid, reinforced, chain, axis)
    except NumericalError as exc:
        raise TdemError(file, f"rebar[{bars[0]}].link", f'"composite" needs the remeshing '
                        f"correction of the chain links, which this solid's lattice does not "
                        f"give ({exc}; its tension test along {'xyz'[axis]} between the solid's "
                        'end layers); use link = "replace" or "parallel", or a solid whose end '
                        "faces are layers of cells", "composite") from None


def default_out(scene: Scene) -> Path:
    return Path("out") / scene.name


# Stop reasons. A run stopped for one of FAILED_STOPS has valid results up to its last event
# only (the command line exits 1); "max_events" is the one a --resume with more events continues.
TERMINAL_STOPS = ("disconnected", "local_failure", "force_drop", "displacement",
                  "no_breakable_beam", "ill_conditioned", "displacement_limit")
# called once, in order, after the first event a run of this process records (tdem.cli holds a
# run's set-up warnings until then: bad input found in the set-up gets its one error line alone)
FIRST_EVENT_HOOKS: list = []
FAILED_STOPS = ("ill_conditioned",)     # exit 1; "displacement_limit" is the run's natural end
UNCRACKED = 0.8                 # a peak at this share of the initial secant stiffness is uncracked


def run_scene(scene: Scene, out: Path, resume: bool = False, max_events: int | None = None,
              arch: str = "cpu", overwrite: bool = False, progress: str | None = None,
              keep_partial: bool = True) -> dict:
    """Run a scene into ``out``; returns the summary written to out/summary.json.

    ``out`` must be missing or empty, or hold an earlier tdem run (of this scene with
    ``resume``, of any scene with ``overwrite``; see tdem.outdir). ``resume`` of a finished
    run changes nothing and returns its summary. ``progress``: None (silent), "auto" (a bar on
    a terminal, else a line every output.every events; silent with CI set), "bar" or "lines"
    (``make_progress``). ``keep_partial`` False: a new run that fails, however it fails,
    leaves nothing of its own in ``out`` (no checkpoint to resume), so that the same call can be
    made again.
    """
    out = Path(out)
    if resume and overwrite:
        raise TdemError("command line", "--overwrite", "give either --resume or --overwrite",
                        has_value=False)
    mode = "resume" if resume else ("overwrite" if overwrite else "new")
    state = outdir.check(out, scene.name, mode)            # writes nothing
    if resume and state in ("missing", "empty", "started"):  # killed before its first checkpoint:
        resume, overwrite = False, state == "started"       # a resume from event 0
        mode = "overwrite" if overwrite else "new"
    if resume and (done := finished_summary(out, scene, max_events)) is not None:
        return done
    t0 = time.perf_counter()
    pipe = prepare(scene)
    if resume and scene.analysis.kind != "homogenize":   # a corrupt checkpoint changes nothing
        path = out / outdir.CHECKPOINT
        with _not_taken(out):
            ck = io.read_npz(path)
            checkpoint.check(ck, path, pipe, TERMINAL_STOPS)
            _resumed_reactions(out / REACTIONS)
        limit = max_events if max_events is not None else scene.analysis.max_events
        if int(ck["events"]) > limit:       # its events past the limit cannot be undone
            raise TdemError(str(out), "--max-events" if max_events is not None else "analysis.max_events",
                            f"the run in this folder is at event {int(ck['events'])}, past the limit: "
                            "a resume cannot go back (replace the run with --overwrite)", limit)
    with outdir.claim(out, scene.name, mode) as held:
        try:
            if scene.analysis.kind == "homogenize":
                return _homogenize(pipe, out, arch, t0)
            return FractureRun(pipe, out, arch, max_events, progress).run(resume, t0)
        except (TdemError, NumericalError) as exc:
            if not resume and (isinstance(exc, TdemError) or scene.analysis.kind == "homogenize"
                               or not keep_partial):
                held.abandon()                      # found before any result: leave nothing
            raise
        except BaseException as exc:                # an internal failure (MemoryError, ...):
            started = outdir.folder_state(out) == "started"
            if not resume and (started and isinstance(exc, Exception) or not keep_partial):
                held.abandon()                      # no checkpoint to resume: the same command
            raise                                   # can be run again; else --resume continues


def unwritable(exc: OSError, out: Path) -> TdemError:
    """The user error of an output folder that cannot be written (disk full, ...): the file it
    failed on, and how to go on (--resume where a checkpoint is left, else the same command:
    a run that failed before its first checkpoint leaves nothing of its own)."""
    try:
        again = "resume with --resume" if outdir.folder_state(out) == "resumable" else \
            "run the same command again"
    except OSError:
        again = "run the same command again"
    return TdemError(exc.filename or str(out), "", f"cannot write ({exc.strerror or exc}); "
                     f"free the space or fix the folder, then {again}", has_value=False)


def _homogenize(pipe: Pipeline, out: Path, arch: str, t0: float) -> dict:
    """Virtual tension along each axis: no event, so curve.csv and cracks.csv hold their
    headers only, and the summary's event fields are those of a run without events. The
    snapshot, ParaView files and pictures are of event 0: the tension test along x, intact."""
    from .homogenize import homogenize
    fields: list[np.ndarray] = []
    result = homogenize(pipe.model, pipe.solid, fields)
    summary = _base_summary(pipe, arch) | {
        "events": 0, "broken_beams": 0, "stop_reason": "homogenized", "peak_force": 0.0,
        "displacement_at_peak": 0.0, "refactorizations": 0,
        "wall_seconds": time.perf_counter() - t0, "seconds_per_event": 0.0} | result
    io.atomic_write(out / "curve.csv", io.curve_text(np.zeros((0, 5))))
    io.atomic_write(out / "cracks.csv", cracks_csv(np.zeros((0, 12))))
    write_measures(out, np.zeros((0, len(WIDTH_COLUMNS))), np.zeros((0, len(STAGE_COLUMNS))))
    io.write_json(out / "summary.json", summary)      # a non-finite result stops here, before the state
    _homogenized_state(pipe, out, fields)
    record.write_scene_record(out, pipe.scene)
    if pipe.scene.output.render:
        from .render import render_run
        render_run(out)
    outdir.write_marker(out, pipe.scene.name, finished=True)
    return summary


def _homogenized_state(pipe: Pipeline, out: Path, fields: list[np.ndarray]) -> None:
    """A homogenize run's event 0 (the tension test along x, no beam broken) as a fracture
    run writes a snapshot: lattice.npz, snapshots/snapshot_0000000.npz and, with output.vtu,
    the particles' VTU file in tdem.pvd (no cracks VTU: meshio cannot read one without cells). The other axes' displacements go into the particles' VTU as displacement_y
    (and displacement_z)."""
    lat, model, u = pipe.lattice, pipe.model, fields[0]
    io.save_lattice(out / "lattice.npz", lat, [b.points for b in pipe.scene.rebars], pipe.solid.lo, pipe.solid.hi)
    state = np.zeros(lat.beam_count, dtype=np.int32)
    io.write_npz(out / "snapshots" / "snapshot_0000000.npz", event=0, load_factor=1.0, u1=u,
                 beam_state=state, broken_event=np.full(lat.beam_count, -1, dtype=np.int64),
                 pinned=np.zeros(lat.particle_count, dtype=bool))
    if not pipe.scene.output.vtu:
        return
    nodes, rot = lat.beam_nodes, slice(2, 3) if lat.dim == 2 else slice(3, 6)
    from .lattice import axial_strain
    eps = axial_strain(u, nodes, lat.beam_normal, lat.beam_length)
    dth = np.linalg.norm(u[nodes[:, 1], rot] - u[nodes[:, 0], rot], axis=1)
    extra = {f"displacement_{a}": f for a, f in zip("yz", fields[1:])}
    sec = forces.sections(model, state)
    io.write_vtu_particles(out / "vtu" / "particles_0000000.vtu", lat, u, state,
                           breaking_index(eps, dth, model.inv_eps_cr, model.inv_theta_cr), extra,
                           beam_fields(pipe, sec, u))
    io.write_pvd(out / "tdem.pvd", [(0, 0, "vtu/particles_0000000.vtu")])    # no crack: no cracks VTU


@contextlib.contextmanager
def _not_taken(out: Path):
    """A resume's reads of the folder before it takes the lock: a file that is not as it should
    be because another run (an --overwrite) took the folder meanwhile is that run's doing, and
    the error says so, not that the file is damaged."""
    try:
        yield
    except TdemError:
        pid = outdir.holder(out)
        if pid is not None:
            raise outdir.busy(out, pid) from None
        raise


def finished_summary(out: Path, scene: Scene, max_events: int | None) -> dict | None:
    """The summary of a finished run in ``out`` that a resume would not extend, else None."""
    if outdir.folder_state(out) != "finished":
        return None
    if scene.analysis.kind != "homogenize":
        path = Path(out) / outdir.CHECKPOINT
        with _not_taken(out):
            ck = io.read_npz(path)
            checkpoint.check_origin(ck, path, scene)
        limit = max_events if max_events is not None else scene.analysis.max_events
        if str(ck["stop_reason"]) not in TERMINAL_STOPS and int(ck["events"]) < limit:
            return None
    return read_summary(out)


def _base_summary(pipe: Pipeline, arch: str) -> dict:
    lat = pipe.lattice
    nd = pipe.model.dofs_per_particle
    return {"scene": pipe.scene.name, "dim": lat.dim, "seed": pipe.scene.seed, "arch": arch,
            "particles": lat.particle_count, "beams": lat.beam_count,
            "dofs": lat.particle_count * nd,
            "free_dofs": int(len(pipe.dofmap.free)) if pipe.dofmap is not None else lat.particle_count * nd,
            "steel_beams": int(np.sum(lat.beam_kind == BeamKind.STEEL)),
            "interface_beams": int(np.sum(lat.beam_kind == BeamKind.INTERFACE))}


# ----------------------------------------------------------------------------- progress
def force_text(newtons: float) -> str:
    """A force in engineering units: kN below 1 MN, MN from it, 4 significant digits."""
    if abs(newtons) >= 1e6:
        return f"{newtons / 1e6:.4g} MN"
    return f"{newtons / 1e3:.4g} kN"


def length_text(metres: float) -> str:
    """A displacement or width in mm, 4 significant digits."""
    return f"{metres * 1e3:.4g} mm"


def progress_style(mode: str | None, stream=None) -> str | None:
    """"bar", "lines" or None for a ``progress`` argument: "auto" is a bar on a terminal and
    lines otherwise (a pipe, a log file), nothing with the CI environment variable set."""
    stream = stream or sys.stderr
    if mode in (None, False) or mode == "auto" and os.environ.get("CI"):
        return None
    if mode == "auto":
        return "bar" if stream.isatty() else "lines"
    if mode not in ("bar", "lines"):
        raise TdemError("tdem.run", "progress", 'must be None, "auto", "bar" or "lines"', mode)
    return mode


class Progress:
    """A run's progress on stderr: a tqdm bar over its target (stop_displacement when set,
    the largest displacement so far against it; else max_events), or one line every
    output.every events: event, load factor, force (kN), displacement (mm), broken beams,
    events per second; a last line when it ends."""

    def __init__(self, scene: Scene, max_events: int, style: str, stream=None):
        self.name, self.every, self.max_events = scene.name, scene.output.every, max_events
        self.target = scene.analysis.stop_displacement
        self.style, self.stream, self.bar = style, stream or sys.stderr, None
        self.t0 = self.t_last = time.perf_counter()
        self.e0 = self.e_last = 0
        self.reach, self.last = 0.0, None

    def start(self, events: int, rows: list) -> None:
        self.e0 = self.e_last = events
        self.reach = max((r[2] for r in rows), default=0.0)
        if self.style == "bar":
            from tqdm import tqdm
            total, unit = (self.target * 1e3, "mm") if self.target else (self.max_events, "ev")
            self.bar = tqdm(total=total, unit=unit, dynamic_ncols=True, file=self.stream,
                            desc=self.name, bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} "
                            "{unit} [{elapsed}<{remaining}{postfix}]")
            self.bar.n = self._done(events)
            self.bar.update(0)

    def _done(self, events: int) -> float:
        """The bar's count: mm reached (to 1 um) against stop_displacement, or events."""
        return round(min(self.reach, self.target) * 1e3, 3) if self.target else events

    def event(self, ev, broken_event: np.ndarray) -> None:
        self.reach = max(self.reach, ev.displacement)
        if self.bar is not None:
            self.bar.n = self._done(ev.index)         # set, not summed: a clean count
            self.bar.update(0)
            self.last = (ev, broken_event)
            if self.bar.n == self.bar.total or time.perf_counter() - self.t_last > 0.5:
                self.t_last = time.perf_counter()
                self._postfix(ev, broken_event)
        elif ev.index % self.every == 0:
            now = time.perf_counter()
            rate = (ev.index - self.e_last) / max(now - self.t_last, 1e-9)
            self.t_last, self.e_last = now, ev.index
            self._line(f"event {ev.index}, load factor {ev.load_factor:.5g}, force "
                       f"{force_text(ev.force)}, displacement {length_text(ev.displacement)}, "
                       f"{int(np.count_nonzero(broken_event > 0))} broken beams, "
                       f"{rate:.4g} events/s")

    def _postfix(self, ev, broken_event: np.ndarray, refresh: bool = True) -> None:
        self.bar.set_postfix_str(f"event {ev.index}, {force_text(ev.force)}, "
                                 f"{int(np.count_nonzero(broken_event > 0))} broken", refresh)

    def _line(self, text: str) -> None:
        self.stream.write(f"{self.name}: {text}\n")
        self.stream.flush()

    def close(self, summary: dict | None) -> None:
        """The bar closed; in lines, the end of the run in engineering units."""
        if self.bar is not None:
            if self.last is not None:
                self._postfix(*self.last, refresh=False)
            self.bar.close()
            return
        if summary is not None:
            rate = (summary["events"] - self.e0) / max(time.perf_counter() - self.t0, 1e-9)
            self._line(f"done: {end_text(summary)}, {rate:.4g} events/s")


def end_text(summary: dict) -> str:
    """A finished run in words and engineering units: events, stop, peak and its displacement."""
    text = f"{summary['events']} events, stop {summary['stop_reason']}"
    if "peak_stress" in summary:
        return text + f", peak stress {summary['peak_stress'] / 1e6:.4g} MPa at strain " \
            f"{summary['strain_at_peak'] * 1e3:.4g} per mille"
    return text + f", peak {force_text(summary['peak_force'])} at " \
        f"{length_text(summary['displacement_at_peak'])}"


def make_progress(mode: str | None, scene: Scene, max_events: int) -> Progress | None:
    style = progress_style(mode)
    return Progress(scene, max_events, style) if style else None


def uncracked_peak(rows: list, peak: tuple[float, float]) -> bool:
    """Whether the peak so far (force, displacement) came with the member uncracked: its secant
    stiffness F / d at least UNCRACKED x that of the first event (the intact member's)."""
    first, (force, disp) = rows[0], peak
    return disp > 0 and first[2] > 0 and force / disp >= UNCRACKED * first[3] / first[2]


def force_dropped(rows: list, peak: tuple[float, float], drop: float, strength_test: bool,
                  reinforced: bool, window: int = ENVELOPE_WINDOW) -> bool:
    """The force-drop stop after the last of ``rows`` (curve rows, the last the event just
    recorded; docs/engineering.md, "Force-drop stop"): the event's force below ``drop`` x the
    peak; for a strength test, and for a member with steel bars while its peak is that of the
    uncracked member, the envelope instead, the largest force of the last ``window`` events
    (tdem.material.envelope_window), so that a first crack whose force the bars take up again
    does not end the run."""
    if not strength_test and not (reinforced and uncracked_peak(rows, peak)):
        return rows[-1][3] < drop * peak[0]
    return envelope_fell([r[3] for r in rows[-window:]], peak[0], drop, window)


class ServiceTracker:
    """The event nearest a service force before the peak, followed as the run goes: ``best``
    among the events up to the peak so far, ``after`` among those after it (they become
    eligible when a later event sets a new peak). Each is (event, load factor, displacement,
    force, u1 copy) or None; ties go to the earlier event."""

    def __init__(self, force: float):
        self.force = force
        self.best = self.after = None

    def _nearer(self, a, b):
        if a is None or b is None:
            return a if b is None else b
        return b if abs(b[3] - self.force) < abs(a[3] - self.force) else a

    def update(self, ev, new_peak: bool) -> None:
        mine = (ev.index, ev.load_factor, ev.displacement, ev.force, None)
        if new_peak:
            chosen = self._nearer(self._nearer(self.best, self.after), mine)
            self.best, self.after = chosen, None
        else:
            chosen = self.after = self._nearer(self.after, mine)
        if chosen is mine:            # the only candidate whose state is kept: copy it
            kept = (*mine[:4], ev.u1.copy())
            if new_peak:
                self.best = kept
            else:
                self.after = kept

    def arrays(self, shape: tuple) -> dict[str, np.ndarray]:
        """The checkpoint's service_* members (event -1 for no candidate)."""
        both = (self.best, self.after)
        return {"service_events": np.array([c[0] if c else -1 for c in both], dtype=np.int64),
                "service_values": np.array([c[1:4] if c else (0.0, 0.0, 0.0) for c in both],
                                           dtype=np.float64),
                "service_u1": np.stack([c[4] if c else np.zeros(shape) for c in both])}

    def restore(self, ck: dict) -> None:
        got = [None if e < 0 else (int(e), *map(float, v), u.copy()) for e, v, u in
               zip(ck["service_events"], ck["service_values"], ck["service_u1"])]
        self.best, self.after = got


class FractureRun:
    """One fracture run: the Predictor plus records, snapshots, checkpoints and stop rules."""

    def __init__(self, pipe: Pipeline, out: Path, arch: str, max_events: int | None,
                 progress: str | None = None):
        self.pipe, self.out, self.arch = pipe, Path(out), arch
        a = pipe.scene.analysis
        self.max_events = max_events if max_events is not None else a.max_events
        self.progress = make_progress(progress, pipe.scene, self.max_events)
        self.reinforced = any(bar.steel for bar in pipe.scene.rebars)
        self.frame = member_frame(pipe.scene, pipe.solid.lo, pipe.solid.hi)
        force = pipe.scene.output.service_force
        self.service = ServiceTracker(force) if force is not None else None
        self.rows: list[list[float]] = []
        self.broken_event = np.full(pipe.lattice.beam_count, -1, dtype=np.int64)
        self.snapshots: list[int] = []
        self.crack_rows: list[np.ndarray] = []
        self._crack_entries = 0           # crack_rows' length once the writer's jobs given are done
        self.final: list | tuple | None = None     # a last, non-periodic snapshot: (event, crack rows)
        self.peak = (0.0, 0.0)
        self.loop_seconds = 0.0
        self.wall_before = 0.0            # wall time of earlier processes of a resumed run (s)
        self.t0 = 0.0
        self.stop_reason = ""             # "" while running, then one of TERMINAL_STOPS or max_events
        self.stop_detail = ""
        self.displacement_limit = displacement_limit(pipe.solid)
        self.local_failure: dict | None = None
        self.refused = None               # an event the predictor took but the run did not record
        self.regions = reaction_regions(pipe)
        self.reactions: dict[int, list] = {}   # snapshot event -> its reactions.csv rows
        self.writer: OrderedWriter | None = None  # the loop's file writes, in order (tdem.writer)

    def run(self, resume: bool, t0: float) -> dict:
        scene, a = self.pipe.scene, self.pipe.scene.analysis
        self.t0 = t0
        pred = platens.predictor(self.pipe.model, self.pipe.dofmap, a, str(scene.path))
        if resume:
            self._restore(pred)
        # the lattice file, written again on a resume (it is the scene's and the seed's, which the
        # checkpoint binds): a damaged or deleted copy does not outlive the run
        io.save_lattice(self.out / "lattice.npz", self.pipe.lattice,
                        [b.points for b in scene.rebars], self.pipe.solid.lo, self.pipe.solid.hi)
        outdir.write_marker(self.out, scene.name, loop_seconds=self.loop_seconds,
                            wall_seconds=self._wall())
        if self.progress is not None:
            self.progress.start(pred.state.events, self.rows)
        summary = None
        try:
            self.writer = OrderedWriter()     # the loop's files, written beside it, in order
            try:
                self._loop(pred)
                self.writer.flush()           # raises a failed write's error
            finally:
                self.writer.close()           # the writes given so far done: a consistent folder
                self.writer = None            # the final files are written at once, in order
            summary = self._summary(pred, self._wall())
            self._finish(summary)
        finally:
            if self.progress is not None:
                self.progress.close(summary)
        return summary

    def _loop(self, pred) -> None:
        """Events until a stop rule holds; a checkpoint at every periodic snapshot and at the end."""
        every = self.pipe.scene.output.every
        done, last = self._stopped(pred), None
        t_loop = time.perf_counter()
        written_by = None                   # the event by which the last checkpoint is on disk
        while not done:
            ev = self._step(pred)
            if ev is None:                  # stopped without a valid new event
                self._close(pred, last)
                break
            if written_by is not None and ev.index >= written_by:
                self.writer.flush()         # a checkpoint is on disk half way to the next one
                written_by = None
            self._record(ev)
            for hook in list(FIRST_EVENT_HOOKS) if last is None else ():
                hook()
            done = self._stopped(pred, ev)
            periodic = ev.index % every == 0
            if done or periodic:
                self._snapshot(pred, ev, periodic)
                self.loop_seconds += time.perf_counter() - t_loop
                t_loop = time.perf_counter()
                self._checkpoint(pred)
                if self.writer is not None:
                    written_by = ev.index + max(1, every // 2)
            last = ev
            if self.progress is not None:
                self.progress.event(ev, self.broken_event)
        self.loop_seconds += time.perf_counter() - t_loop

    def _step(self, pred):
        """The next event, or None (stop_reason set) when there is no valid one."""
        try:
            ev = pred.step()
        except StopIteration:
            self.stop_reason = "no_breakable_beam"
            return None
        except IllConditioned as exc:
            self.stop_reason, self.stop_detail = "ill_conditioned", str(exc)
            return self._refuse_at_start()
        target = self.pipe.scene.analysis.stop_displacement
        if ev.displacement > self.displacement_limit and self.rows and target is not None \
                and ev.displacement >= target:
            self.stop_reason = "displacement"     # the target comes before that event
            self.refused = ev
            return None
        if ev.displacement > self.displacement_limit:
            self.refused = ev
            self.stop_reason = "displacement_limit"
            self.stop_detail = (f"event {ev.index} needs a displacement of {ev.displacement:.3g} m, "
                                f"beyond {100 * DISPLACEMENT_LIMIT:g} % of the specimen size "
                                f"(limit {self.displacement_limit:.3g} m)")
            return self._refuse_at_start(ev)
        return ev

    def _refuse_at_start(self, ev=None) -> None:
        """A failed first event means the scene cannot be run: supports that barely hold it, or
        (the specimen stiff, its first event far) a load that strains no beam to its criterion."""
        if not self.rows and ev is not None and self._stiff(ev):
            scene = self.pipe.scene
            key = "analysis.mode" if scene.analysis.kind == "uniaxial" else "load"
            described = "; ".join(f"{x.region.describe()}: " +
                                  " ".join(f"{k}={v:g}" for k, v in x.displacement) for x in scene.loads)
            raise TdemError(scene.path, key, f"the load breaks no beam ({self.stop_detail}): no beam "
                            "reaches its criterion under it (pure compression of a regular grid?)",
                            described or scene.analysis.mode)
        if not self.rows:
            described = "; ".join(f"{s.region.describe()}: {' '.join(s.fix)}"
                                  for s in self.pipe.scene.supports)
            raise TdemError(self.pipe.scene.path, "support", "the supports barely hold the "
                            f"specimen ({self.stop_detail}); fix more dofs", described)
        return None

    def _close(self, pred, last) -> None:
        """The stop came without an event: the last event becomes the final snapshot."""
        if last is not None and not (self.snapshots and self.snapshots[-1] == last.index):
            self._snapshot(pred, last, periodic=False)
        self._checkpoint(pred)

    # -------------------------------------------------------------- records and stop rules
    def _record(self, ev) -> None:
        self.rows.append([ev.index, ev.load_factor, ev.displacement, ev.force, ev.beam])
        if not ev.disconnected:
            if len(ev.beams):
                self.broken_event[ev.beams] = ev.index
        else:
            self.broken_event[ev.beams[:-1]] = ev.index
        new_peak = ev.force > self.peak[0]
        if new_peak:
            self.peak = (ev.force, ev.displacement)
        if self.service is not None:
            self.service.update(ev, new_peak)

    def _stiff(self, ev) -> bool:
        """Whether the event's force over its displacement is that of a specimen, not of a
        mechanism: F / (E_b A d / L) above 1e-4, A and L from the solid's size (2D: times the
        thickness)."""
        size = float(np.max(self.pipe.solid.size))
        area = size * (self.pipe.lattice.thickness if self.pipe.lattice.dim == 2 else size)
        elastic = self.pipe.scene.concrete.E_b * area * ev.displacement / size
        return abs(ev.force) > 1e-4 * elastic

    def _stopped(self, pred, ev=None) -> bool:
        a = self.pipe.scene.analysis
        if ev is not None and ev.disconnected:
            self.local_failure = local_failure(self.pipe, ev.cut)
            self.stop_reason = "local_failure" if self.local_failure else "disconnected"
            return True
        if ev is not None and a.stop_force_drop is not None and self._force_dropped(ev):
            self.stop_reason = "force_drop"
            return True
        if ev is not None and a.stop_displacement is not None and ev.displacement >= a.stop_displacement:
            self.stop_reason = "displacement"
            return True
        if self.stop_reason in TERMINAL_STOPS:
            return True
        self.stop_reason = "max_events" if pred.state.events >= self.max_events else ""
        return self.stop_reason != ""

    def _force_dropped(self, ev) -> bool:
        """Below stop_force_drop x the peak (``force_dropped``)."""
        return force_dropped(self.rows, self.peak, self.pipe.scene.analysis.stop_force_drop,
                             self.pipe.uniaxial is not None, self.reinforced,
                             envelope_window(self.pipe.model))

    # -------------------------------------------------------------- snapshots
    def _snapshot(self, pred, ev, periodic: bool) -> None:
        """Snapshot files at a recorded point. Only periodic ones enter the checkpointed history,
        so that a run stopped early and resumed lists the same snapshots as one never stopped."""
        lat = self.pipe.lattice
        state = pred.state.beam_state.copy()
        before = (self.broken_event > 0) & (self.broken_event < ev.index)
        state[(state == BROKEN) & ~before] = 0
        broken = np.flatnonzero(before)
        u = ev.load_factor * ev.u1
        broken_event = self.broken_event.copy()
        if periodic:
            self.snapshots.append(ev.index)
            self.final = None
            self._crack_entries += 1
        else:
            self.final = [ev.index, None]          # its crack rows: filled by the job below
        tag = f"{ev.index:07d}"
        write = self._write
        write(io.write_npz, self.out / "snapshots" / f"snapshot_{tag}.npz", event=ev.index,
              load_factor=ev.load_factor, u1=ev.u1.copy(), beam_state=state,
              broken_event=broken_event, pinned=pred.state.pinned.copy())
        vtu = (self.out / "vtu", tag, self.pipe, u, state, ev.eps * ev.load_factor,
               ev.dth * ev.load_factor) if self.pipe.scene.output.vtu else None
        # the sections, nodal forces and reactions, the crack table (output only) and the VTU
        # files that show them: on the writer's thread, in order, so each checkpoint job after
        # it finds its rows
        write(self._snapshot_outputs, ev.index, ev.load_factor, self._sections(pred, ev, state),
              u, self._snapshot_events(), lat, broken, broken_event, self.final, vtu)
        if vtu is not None:
            broke = self.broken_event[self.broken_event > 0]
            first = int(broke.min()) if len(broke) else None     # snapshots after it have cracks
            entries = []
            for k in self._snapshot_events():
                entries.append((k, 0, f"vtu/particles_{k:07d}.vtu"))
                if first is not None and k > first:
                    entries.append((k, 1, f"vtu/cracks_{k:07d}.vtu"))
            write(io.write_pvd, self.out / "tdem.pvd", entries)

    def _snapshot_outputs(self, index: int, load_factor: float, sections: tuple, u, events: list,
                          lat, broken, broken_event, final: list | None, vtu) -> None:
        """A snapshot's outputs from its arrays: the sections (``sections``: forces.sections'
        arguments after the model), the nodal forces, the reactions and reactions.csv (the rows
        of ``events``), then the crack table and the VTU files (``_cracks``; ``vtu``: the first
        arguments of write_vtu_snapshot before the sections, or None)."""
        sec = forces.sections(self.pipe.model, *sections)
        nodal = forces.nodal_forces(lat, sec, u)
        self.reactions[index] = forces.reaction_rows(index, load_factor, self.regions, nodal)
        io.atomic_write(self.out / REACTIONS, self._reactions_text(events))
        self._cracks(lat, u, broken, broken_event, index, final,
                     None if vtu is None else vtu + (sec, nodal))

    def _cracks(self, lat, u, broken, broken_event, index: int, final: list | None, vtu) -> None:
        """A snapshot's crack table: a periodic one's rows appended to crack_rows, a final one's
        into ``final``; then its VTU files (``vtu``: write_vtu_snapshot's first arguments)."""
        rows, ids, opening = crack_table(lat, u, broken, broken_event, index)
        if final is None:
            self.crack_rows.append(rows)
        else:
            final[1] = rows
        if vtu is not None:
            write_vtu_snapshot(*vtu, broken, opening, ids)

    def _write(self, fn, *args, **kwargs) -> None:
        """``fn(*args, **kwargs)``, a file write of the loop, on the run's writer thread (in the
        order given: tdem.writer) or, outside ``run``, at once. The arguments must be copies."""
        if self.writer is not None:
            self.writer.submit(fn, *args, **kwargs)
        else:
            fn(*args, **kwargs)

    def _snapshot_events(self) -> list[int]:
        return self.snapshots + ([self.final[0]] if self.final else [])

    def _sections(self, pred, ev, state: np.ndarray) -> tuple:
        """forces.sections' arguments after the model (copies) for the sections the event's unit
        solution was solved with: the predictor's, less the secant or saw-tooth step the event
        (or an event taken after it but not recorded) made."""
        model = self.pipe.model
        stage = pred.state.yield_stage.copy() if model.yield_strain is not None else None
        tooth = pred.state.tooth.copy() if model.soften is not None else None
        slip = pred.state.bond_stage.copy() if model.bond is not None else None
        later = self.refused is not None and self.refused.index > ev.index
        for e in (ev, self.refused) if later else (ev,):
            if e.kind == "steel" and stage is not None:
                stage[e.beam] -= 1
            if e.kind == "sawtooth" and tooth is not None:
                tooth[e.beam] -= 1
            if e.kind == "bond" and slip is not None:
                slip[pred.law("bond").link_of[e.beam]] -= 1
        contact = pred.state.contact.copy() if self.pipe.scene.analysis.contact != "none" else None
        return state, stage, tooth, contact, slip

    def _reactions_text(self, events: list[int]) -> str:
        """reactions.csv holding the rows of the snapshots ``events``."""
        return forces.reactions_csv([r for k in events for r in self.reactions.get(k, [])])

    def _write_reactions(self) -> None:
        self._write(io.atomic_write, self.out / REACTIONS, self._reactions_text(self._snapshot_events()))

    def _drop_stale_snapshots(self) -> None:
        keep = {f"{k:07d}" for k in self._snapshot_events()}
        for folder, pattern in (("snapshots", "snapshot_[0-9]*.npz"), ("vtu", "particles_[0-9]*.vtu"),
                                ("vtu", "cracks_[0-9]*.vtu")):
            for f in (self.out / folder).glob(pattern):
                if outdir.own_file(folder, f.name) and f.stem.rsplit("_", 1)[-1] not in keep:
                    f.unlink()

    # -------------------------------------------------------------- checkpoints
    def _checkpoint(self, pred) -> None:
        """curve.csv, then checkpoint.npz (each atomic), then the marker with the loop time (the
        one thing that differs between runs, kept out of the checkpoint)."""
        write = self._write
        rows = self.rows[:]             # its rows never change: the arrays made on the writer's thread
        write(_write_curve, self.out / "curve.csv", rows)
        state = {k: np.array(v, copy=True) for k, v in pred.checkpoint().items()}
        write(
            self._write_checkpoint, self._crack_entries, self.final,
            self.out / outdir.CHECKPOINT, digest=self.pipe.scene.digest, seed=self.pipe.scene.seed,
            stop_reason=self.stop_reason, stop_detail=self.stop_detail, **state,
            rows=rows, broken_event=self.broken_event.copy(),
            stats=np.array([pred.state.max_residual, pred.state.residual_floor, self.peak[0],
                            self.peak[1]]),
            snapshots=np.array(self.snapshots, dtype=np.int64),
            local_failure=json.dumps(self.local_failure or {}, sort_keys=True),
            **(self.service.arrays(self._u_shape()) if self.service is not None else {}))
        write(outdir.write_marker, self.out, self.pipe.scene.name, loop_seconds=self.loop_seconds,
              wall_seconds=self._wall())

    def _write_checkpoint(self, entries: int, final, path: Path, **arrays) -> None:
        """checkpoint.npz with the crack rows of the snapshots before it (the first ``entries``
        of crack_rows, and ``final``'s): a job after their _cracks jobs."""
        rows = self.crack_rows[:entries]
        final_event, final_rows = final if final else (0, np.zeros((0, 12)))
        out = {}
        for name, value in arrays.items():        # the members in their order, those after snapshots
            out[name] = np.array(value, dtype=np.float64).reshape(-1, 5) if name == "rows" else value
            if name == "snapshots":
                out.update(crack_rows=np.concatenate(rows) if rows else np.zeros((0, 12)),
                           final_event=final_event, final_rows=final_rows)
        io.write_npz(path, **out)

    def _u_shape(self) -> tuple[int, int]:
        return (self.pipe.lattice.particle_count, self.pipe.model.dofs_per_particle)

    def _wall(self) -> float:
        """The run's wall time so far: this process's and, after a resume, the earlier ones'
        up to their last checkpoint."""
        return self.wall_before + time.perf_counter() - self.t0

    def _restore(self, pred) -> None:
        path = self.out / outdir.CHECKPOINT
        ck = io.read_npz(path)
        checkpoint.check(ck, path, self.pipe, TERMINAL_STOPS)
        self.rows = ck["rows"].tolist()
        self.broken_event = ck["broken_event"].copy()
        self.snapshots = ck["snapshots"].tolist()
        self.crack_rows = [ck["crack_rows"]]
        self._crack_entries = 1
        self.stop_reason, self.stop_detail = str(ck["stop_reason"]), str(ck["stop_detail"])
        self.local_failure = checkpoint.local_failure_of(ck, path)
        self.final = (int(ck["final_event"]), ck["final_rows"]) if int(ck["final_event"]) else None
        _, _, peak_f, peak_d = ck["stats"].tolist()
        self.peak = (peak_f, peak_d)
        self.loop_seconds, self.wall_before = self._restored_seconds()
        if self.service is not None:
            self.service.restore(ck)
        pred.restore(ck)
        if not self._stopped(pred):
            self.final = None               # the run goes on: it had ended only at max_events
        self._drop_stale_snapshots()
        keep = set(self._snapshot_events())
        for row in _resumed_reactions(self.out / REACTIONS):
            if row[0] in keep:
                self.reactions.setdefault(row[0], []).append(row)

    def _restored_seconds(self) -> tuple[float, float]:
        """(loop, wall) time of the earlier processes: in the marker while the run is open, else
        from the finished run's summary (seconds_per_event times events, wall_seconds)."""
        marker = outdir.read_marker(self.out) or {}
        if isinstance(marker.get("loop_seconds"), (int, float)):
            wall = marker.get("wall_seconds")
            return float(marker["loop_seconds"]), float(wall) if isinstance(wall, (int, float)) else 0.0
        try:
            s = read_summary(self.out)
            return float(s["seconds_per_event"]) * float(s["events"]), float(s["wall_seconds"])
        except (TdemError, KeyError, TypeError, ValueError):
            return 0.0, 0.0

    # -------------------------------------------------------------- final files
    def _summary(self, pred, wall: float) -> dict:
        s = _base_summary(self.pipe, self.arch)
        broken = int(np.sum(self.broken_event > 0))
        s.update({"events": len(self.rows), "broken_beams": broken, "stop_reason": self.stop_reason,
                  "peak_force": self.peak[0], "displacement_at_peak": self.peak[1],
                  "max_residual": pred.state.max_residual, "refactorizations": pred.state.refactorizations,
                  "residual_tol": self.pipe.scene.analysis.residual_tol,
                  "residual_floor": pred.state.residual_floor,
                  "fragments": len(pred.state.pins), "criterion": self.pipe.scene.analysis.criterion,
                  "batch_tolerance": self.pipe.scene.analysis.batch_tolerance,
                  "wall_seconds": wall,
                  "seconds_per_event": self.loop_seconds / len(self.rows) if self.rows else 0.0,
                  "timers": dict(sorted(pred.state.timers.items()))})
        if self.stop_detail:
            s["stop_detail"] = self.stop_detail
        if self.local_failure:
            s["local_failure"] = self.local_failure
        for law in pred.laws:
            s.update(law.summary())
        if self.pipe.uniaxial is not None:
            e, nu = elastic_constants(self.pipe.model, self.pipe.uniaxial,
                                      self.pipe.scene.analysis.friction)
            s.update(strength_summary(np.array(self.rows), self.pipe.uniaxial, e, nu, self.stop_reason))
        return s | self._crack_measures()

    # -------------------------------------------------------------- crack measures
    def _crack_measures(self) -> dict:
        """crack_widths.csv and crack_stages.csv rows (kept for _finish) at every snapshot and
        at the service event; the summary's crack keys (docs/engineering.md)."""
        lat, widths, stages = self.pipe.lattice, [], []
        points = {k: self._snapshot_state(k) for k in self._snapshot_events()}
        best = self.service.best if self.service is not None else None
        if best is not None and best[0] not in points:
            before = np.flatnonzero((self.broken_event > 0) & (self.broken_event < best[0]))
            points[best[0]] = (best[1] * best[4], before, best[1], best[2], best[3])
        for k in sorted(points):
            u, broken, lf, disp, force = points[k]
            w = crack_widths(lat, self.frame, u, broken, self.broken_event, k, force)
            widths.append(w)
            stages.append(crack_stage(w, k, lf, disp, force, best is not None and k == best[0]))
        self.measures = (np.concatenate(widths) if widths else np.zeros((0, len(WIDTH_COLUMNS))),
                         np.array(stages, dtype=np.float64).reshape(-1, len(STAGE_COLUMNS)))
        out = final_crack_keys(stages[-1] if stages else None)    # the last event's snapshot
        if best is not None:
            out["service"] = self._service_summary(points[best[0]][0], stages, best)
        return out

    def _snapshot_state(self, k: int) -> tuple:
        """(u, broken beams, load factor, displacement, force) of the snapshot of event k."""
        snap = io.read_npz(self.out / "snapshots" / f"snapshot_{k:07d}.npz")
        row = self.rows[k - 1]
        lf = float(snap["load_factor"])
        return lf * snap["u1"], np.flatnonzero(snap["beam_state"] == BROKEN), lf, row[2], row[3]

    def _service_summary(self, u: np.ndarray, stages: list, best: tuple) -> dict:
        """summary.json's ``service``: the event nearest output.service_force up to the peak,
        its cracks (tension-face widths w_max, w_mean; bar-level ones; spacing) and, with
        tension bars, EC2's s_r,max and w_k and MC2010's 2 l_s,max and w_d
        (tdem.metrics.code_checks), with the concrete values they used and where from."""
        from .metrics import code_checks
        row = next(r for r in stages if r[0] == best[0])
        c = dict(zip(STAGE_COLUMNS, row))
        out = {"requested_force": self.service.force, "event": best[0], "force": best[3],
               "displacement": best[2], "load_factor": best[1],
               "beyond_peak": self.service.force > self.peak[0],
               "engineering_cracks": int(c["engineering_cracks"]), "cracks": int(c["cracks"]),
               "w_max": c["w_face_max_m"], "w_mean": c["w_face_mean_m"],
               "w_bar_max": c["w_bar_max_m"], "w_bar_mean": c["w_bar_mean_m"],
               "s_rm": c["s_rm_m"], "s_max": c["s_max_m"]}
        f_ct, e_c, source = code_concrete(self.pipe.scene)
        checks = code_checks(self.pipe.scene, self.frame, self.pipe.lattice, u, f_ct, e_c) \
            if f_ct is not None else None
        note = None if checks is not None else "no longitudinal bar in the tension half" \
            if f_ct is not None else "needs output.f_ct and output.E_c (or a [concrete] " \
            "table written by tdem calibrate)"
        keys = ("ec2_w_k", "ec2_s_r_max", "mc2010_w_d", "mc2010_s_r_max")
        out |= {k: None for k in keys} | (checks or {}) | {"concrete_source": source}
        if note:
            out["code_note"] = note
        return _finite_or_none(out)

    def _finish(self, summary: dict) -> None:
        io.atomic_write(self.out / "curve.csv", io.curve_text(np.array(self.rows).reshape(-1, 5)))
        rows = self.crack_rows + ([self.final[1]] if self.final else [])
        rows = np.concatenate(rows) if rows else np.zeros((0, 12))
        io.atomic_write(self.out / "cracks.csv", cracks_csv(rows))
        write_measures(self.out, *self.measures)
        io.write_json(self.out / "summary.json", summary)
        self._write_reactions()
        record.write_scene_record(self.out, self.pipe.scene)
        outdir.remove_renders(self.out)             # pictures of an earlier write-out
        if self.pipe.scene.output.render and self._snapshot_events():
            from .render import render_run
            render_run(self.out)
            if self.pipe.lattice.dim == 3:
                from .interactive import write_run_view
                write_run_view(self.out)
        outdir.write_marker(self.out, self.pipe.scene.name, finished=True)


REACTIONS = "reactions.csv"


def _resumed_reactions(path: Path) -> list[list]:
    """The rows a resumed run carries on from its reactions.csv; a file edited into another
    shape is a TdemError naming it (read before the folder is claimed, so nothing changes)."""
    try:
        return forces.read_reactions(path) if path.is_file() else []
    except ValueError as exc:
        raise TdemError(str(path), "", f"damaged run file, cannot resume ({exc})",
                        has_value=False) from None


def write_vtu_snapshot(folder: Path, tag: str, pipe: Pipeline, u: np.ndarray, state: np.ndarray,
                       eps: np.ndarray, dth: np.ndarray, sec: forces.Sections, nodal: np.ndarray,
                       broken: np.ndarray, opening: np.ndarray, ids: np.ndarray) -> None:
    """A snapshot's VTU files: the particles and beams (P from the event's strains eps and
    rotation jumps dth at its load factor; the reactions, K u on the held dofs; the beams'
    section forces) and, once a beam is broken, the cracks' facets."""
    lat = pipe.lattice
    p = breaking_index(eps, dth, pipe.model.inv_eps_cr, pipe.model.inv_theta_cr)
    held = np.where(pipe.dofmap.constrained.reshape(nodal.shape), nodal, 0.0)
    io.write_vtu_particles(folder / f"particles_{tag}.vtu", lat, u, state, p, {"reaction": held},
                           beam_fields(pipe, sec, u))
    if len(broken):                 # no facet: no cracks VTU (meshio reads none without cells)
        io.write_vtu_cracks(folder / f"cracks_{tag}.vtu", lat, broken, opening, ids)


def _write_curve(path: Path, rows: list) -> None:
    io.atomic_write(path, io.curve_text(np.array(rows).reshape(-1, 5)))
WIDTHS, STAGES = "crack_widths.csv", "crack_stages.csv"


def write_measures(out: Path, widths: np.ndarray, stages: np.ndarray) -> None:
    """OUT/crack_widths.csv and OUT/crack_stages.csv (docs/engineering.md)."""
    io.atomic_write(Path(out) / WIDTHS, measures_csv(widths, WIDTH_COLUMNS, INTEGER_WIDTH_COLUMNS))
    io.atomic_write(Path(out) / STAGES, measures_csv(stages, STAGE_COLUMNS, INTEGER_STAGE_COLUMNS))


def _finite_or_none(values: dict) -> dict:
    """The dict with its non-finite floats as None (JSON null)."""
    return {k: None if isinstance(v, float) and not np.isfinite(v) else v for k, v in values.items()}


def final_crack_keys(stage: list | None) -> dict:
    """The summary's crack keys at the last recorded point: engineering_cracks, crack_spacing
    (mean spacing of neighbouring engineering cracks, m), crack_width_face_max and
    crack_width_bar_max (m; null where no engineering crack reaches the band)."""
    c = dict(zip(STAGE_COLUMNS, stage)) if stage is not None else {}
    return _finite_or_none({"engineering_cracks": int(c.get("engineering_cracks", 0)),
                            "crack_spacing": c.get("s_rm_m", np.nan),
                            "crack_width_face_max": c.get("w_face_max_m", np.nan),
                            "crack_width_bar_max": c.get("w_bar_max_m", np.nan)})


def code_concrete(scene: Scene) -> tuple[float | None, float | None, str | None]:
    """(f_ct, E_c, where from) for the code checks: output.f_ct and output.E_c, else the values
    tdem calibrate measured, from the ``# measured:`` line it writes above its [concrete]
    table in the scene file (record.calibrate_source); (None, None, None) without either."""
    o = scene.output
    if o.f_ct is not None and o.E_c is not None:
        return o.f_ct, o.E_c, "output"
    from .record import calibrate_source
    try:
        source = calibrate_source(Path(scene.path).read_text())
    except (OSError, UnicodeDecodeError):
        source = None
    got = {}
    for key, name in (("E", "E_c"), ("f_t", "f_ct")):
        m = re.search(rf"(?:^|, ){key} ([0-9.eE+-]+) Pa", source["measured"]) if source else None
        got[name] = float(m[1]) if m else None
    f_ct = o.f_ct if o.f_ct is not None else got["f_ct"]
    e_c = o.E_c if o.E_c is not None else got["E_c"]
    if f_ct is None or e_c is None:
        return None, None, None
    return f_ct, e_c, "output" if (o.f_ct, o.E_c) == (f_ct, e_c) else "calibrate"


def reaction_regions(pipe: Pipeline) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """(name, role, particles, held components (nd,) bool) of the regions whose reactions
    reactions.csv lists: each [[support]] (its ``fix``) and [[load]] (its displacement's
    components) in scene order ("support[0]", ...); a uniaxial test's held and driven faces
    ("x_min", "x_max") and, with frictionless platens, its pinned particle ("pin")."""
    from .scene import DOF_NAMES
    scene, lat = pipe.scene, pipe.lattice
    names = DOF_NAMES[lat.dim]

    def comps(keys) -> np.ndarray:
        return np.isin(names, list(keys))

    if pipe.uniaxial is not None:
        setup, dm = pipe.uniaxial, pipe.uniaxial.dofmap
        held = dm.constrained.reshape(-1, dm.nd)
        axis = "xyz"[setup.axis]
        faces = np.concatenate([setup.first, setup.last])
        out = [(f"{axis}_min", "support", setup.first, held[setup.first].any(axis=0)),
               (f"{axis}_max", "load", setup.last, held[setup.last].any(axis=0))]
        pins = np.setdiff1d(np.flatnonzero(held.any(axis=1)), faces)
        if len(pins):
            out.append(("pin", "support", pins, held[pins].any(axis=0)))
        return out
    out = [(f"support[{i}]", "support", region_particles(s.region, lat.points, lat.cell_index),
            comps(s.fix)) for i, s in enumerate(scene.supports)]
    return out + [(f"load[{i}]", "load", region_particles(x.region, lat.points, lat.cell_index),
                   comps(k for k, _ in x.displacement)) for i, x in enumerate(scene.loads)]


def beam_fields(pipe: Pipeline, sec: forces.Sections, u: np.ndarray) -> dict[str, np.ndarray]:
    """The per-beam cell data of the particles VTU beyond kind, broken and P: N, V, M, M_i,
    M_j (T in 3D) in N and N m, and steel_stress (Pa, steel beams; 0 elsewhere)."""
    lat = pipe.lattice
    out = forces.beam_forces(lat, sec, u)
    area = np.array([bar_area(b.diameter) for b in pipe.scene.rebars])
    out["steel_stress"] = forces.steel_stress(lat, out["N"], area)
    return out


LOCAL_SHARE = 0.1   # a cut-off part below this share of the particles is a local failure


def local_failure(pipe: Pipeline, cut: np.ndarray | None) -> dict | None:
    """The stop's split as a local failure: the smaller part holds under LOCAL_SHARE of the
    particles and some of a load's or support's particles (punched out under a load, torn off
    at a support). Returns {"region": scene key, "particles": count} or None (a member failure,
    broken through)."""
    scene, lat = pipe.scene, pipe.lattice
    if cut is None or len(cut) >= LOCAL_SHARE * lat.particle_count:
        return None
    for item in (*scene.loads, *scene.supports):
        if np.any(np.isin(region_particles(item.region, lat.points, lat.cell_index), cut)):
            return {"region": item.region.key.rsplit(".", 1)[0], "particles": int(len(cut))}
    return None


def replay(pred: Predictor, ops: list, pins: list[np.ndarray]) -> None:
    """Rebuild the factor of a checkpointed state bitwise (Predictor.replay)."""
    pred.replay(ops, pins)


class _RunModule(types.ModuleType):
    """``tdem.run`` is this module and, called, the Python API's ``tdem.run(scene, out=...)``
    (tdem/__init__.py): the import system binds a loaded submodule over the package's
    function of the same name, so the module passes the call on."""

    def __call__(self, *args, **kwargs):
        return sys.modules[__package__]._run(*args, **kwargs)


sys.modules[__name__].__class__ = _RunModule
