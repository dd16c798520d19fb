"""The command line: tdem run | sweep | calibrate | render. Taichi starts here (tdem.backend),
in the sweep's workers and in tests/conftest.py, nowhere else."""
from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import re
import shlex
import signal
import stat
import sys
import threading
import time
from importlib import resources
from pathlib import Path

from .backend import init_taichi  # noqa: F401 - the tests replace cli.init_taichi
from .errors import NumericalError, TdemError, one_line

DEFAULT_SCENE = "default.toml"


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        sys.stderr.write(f"error: command line: {message}\n")
        sys.exit(2)


def _int_at_least(text: str, low: int) -> int:
    if not re.fullmatch(r"\s*[+-]?[0-9]+\s*", text):
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}")
    value = int(text)
    if value < low:
        raise argparse.ArgumentTypeError(f"must be >= {low}, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    return _int_at_least(text, 1)


def _event(text: str) -> int:
    """An event number; 0 is a homogenize run's one snapshot."""
    return _int_at_least(text, 0)


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="tdem", description="Discrete-element cracking of reinforced concrete.")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    r = sub.add_parser("run", help="run a scene")
    r.add_argument("scene")
    r.add_argument("-o", "--out", help="output folder (default out/<scene name>)")
    r.add_argument("--arch", choices=("cpu", "gpu"), default="cpu")
    r.add_argument("--max-events", type=_positive_int)
    r.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.npz")
    r.add_argument("--service-force", type=_number, metavar="N",
                   help="crack widths and the EC2 / MC2010 checks at the event nearest this "
                        "force (N) before the peak (output.service_force)")
    w = sub.add_parser("sweep", help="run a scene once per seed on dask.distributed")
    w.add_argument("scene")
    w.add_argument("--seeds", required=True, help="A-B (inclusive) or A,B,C")
    w.add_argument("-o", "--out", help="sweep folder (default out/<scene name>-sweep)")
    where = w.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive_int, help="LocalCluster workers (default: cores)")
    where.add_argument("--scheduler", help="address of a running dask scheduler")
    w.add_argument("--arch", choices=("cpu", "gpu"), default="cpu")
    r.add_argument("--overwrite", action="store_true",
                   help="replace an earlier tdem run in OUT (only tdem's own files are removed)")
    r.add_argument("--allow-external-files", action="store_true",
                   help="let the scene read files (mesh, bar paths) outside its folder")
    c = sub.add_parser("calibrate", help="find E_b and alpha for a target E and nu")
    c.add_argument("--dim", type=int, choices=(2, 3), required=True)
    c.add_argument("--E", type=_number, required=True, dest="E")
    c.add_argument("--nu", type=_number, required=True)
    c.add_argument("--ft", type=_number, help="tensile strength (Pa): also fit eps_cr")
    c.add_argument("--fc", type=_number, help="compressive strength (Pa): also fit theta_cr")
    size = c.add_mutually_exclusive_group()
    size.add_argument("--cells", type=_positive_int,
                      help="cells per axis of the sample (E and nu only: a cube, default 128 in "
                           "2D, 15 in 3D; with --ft/--fc: n of the 2n x n (x n) prism, default "
                           "20 in 2D, 8 in 3D)")
    size.add_argument("--cell", type=_number, help="grid cell size of the scene (m; with --ft/--fc, "
                                                   "default 0.01 and the prism's default n)")
    c.add_argument("--GF", type=_number, dest="GF", help="fracture energy (J/m^2, with --ft/--fc): "
                   "also fit concrete.G_F so that the tension tests dissipate it at this cell size "
                   "(MC2010: 73 f_cm^0.18, f_cm in MPa)")
    c.add_argument("--failure", choices=("strain", "traction"), default="strain",
                   help="the failure criterion the table is for (with --ft/--fc)")
    c.add_argument("--fc2c", type=_number, help="equibiaxial compressive strength (Pa, with "
                   "--failure traction): the facet law's cap is fitted to it (default MC2010: "
                   "(1.2 - f_ck / 1000) f_c, f_ck = f_c - 8 MPa)")
    c.add_argument("--seed", type=int, help="one seed for the E and nu sample instead of 1..N")
    c.add_argument("--seeds", type=_positive_int, default=3, help="samples (seeds 1..N)")
    c.add_argument("-o", "--out", help="write the [concrete] table to this TOML file")
    c.add_argument("--overwrite", action="store_true",
                   help="let -o replace a file that is not an earlier calibrate output")
    c.add_argument("--arch", choices=("cpu", "gpu"), default="cpu")
    cache = c.add_mutually_exclusive_group()
    cache.add_argument("--cache", metavar="DIR", help="keep each finished virtual test of the "
                       "strength fit here, so that rerunning a killed command resumes (default "
                       "$TDEM_CACHE_DIR, else $XDG_CACHE_HOME/tdem/tests, else ~/.cache/tdem/tests)")
    cache.add_argument("--no-cache", action="store_true", help="compute every virtual test")
    d = sub.add_parser("render", help="picture of a run's crack pattern")
    d.add_argument("out")
    d.add_argument("--event", type=_event)
    d.add_argument("-o", "--output", dest="png")
    rp = sub.add_parser("report", help="one self-contained HTML page of a finished run")
    rp.add_argument("out", metavar="OUT")
    rp.add_argument("-o", "--output", help="the page (default OUT/report.html)")
    return p


LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")


def _log_level() -> str:
    """The level named by TDEM_LOG (default WARNING); another value is a TdemError."""
    level = os.environ.get("TDEM_LOG", "WARNING").strip().upper() or "WARNING"
    if level not in LOG_LEVELS:
        raise TdemError("environment", "TDEM_LOG", f"must be one of {', '.join(LOG_LEVELS)}",
                        os.environ["TDEM_LOG"])
    return level


def _check_solver_threads() -> None:
    """TDEM_SOLVER_THREADS: unset (or empty), 1 or 2; another value is a TdemError."""
    from .solver import SOLVER_THREADS_VAR
    value = os.environ.get(SOLVER_THREADS_VAR, "")
    if value.strip() not in ("", "1", "2"):
        raise TdemError("environment", SOLVER_THREADS_VAR, "must be 1 or 2 (or unset)", value)


class HeldWarnings(logging.Filter):
    """The warnings `tdem run` logs while it sets up, held back: bad input found late in the
    set-up (a law that refuses the scene's other keys, supports that barely hold it) then prints
    its one error line alone. Released (printed, in order) once the run has made its first
    event (tdem.run.FIRST_EVENT_HOOKS) or ends without a user error; dropped with one."""

    def __init__(self) -> None:
        super().__init__()
        # each warning once, however many handlers pass it and however many times the set-up
        # logs it (a lattice built twice, as composite bars' correction builds it, warns twice)
        self.held: dict[tuple, logging.LogRecord] = {}
        self.holding = True
        self.handlers = [h for h in logging.getLogger().handlers if isinstance(h, logging.StreamHandler)]
        for h in self.handlers:
            h.addFilter(self)

    def filter(self, record: logging.LogRecord) -> bool:
        if self.holding and record.levelno >= logging.WARNING:
            self.held.setdefault((record.name, record.levelno, record.getMessage()), record)
            return False
        return True

    def release(self) -> None:
        if not self.holding:
            return
        self.holding = False
        held, self.held = list(self.held.values()), {}
        for record in held:                  # through its logger again: each handler once
            logging.getLogger(record.name).handle(record)

    def close(self, drop: bool) -> None:
        if drop:
            self.held = {}
        self.release()
        for h in self.handlers:
            h.removeFilter(self)


def _printable_streams() -> None:
    """A name the terminal's encoding cannot write (a scene called "béton" under an ASCII locale)
    is written escaped, as Python writes it to stderr, rather than failing the run after its
    results are on disk."""
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")   # stdout holds tdem's JSON only
    _printable_streams()
    args = None
    try:
        logging.basicConfig(level=_log_level(), format="%(levelname)s %(name)s: %(message)s")
        _check_solver_threads()
        args = parser().parse_args(argv) if argv else None
        if args is not None:
            args.argv = list(argv)          # the command a calibrate output records
        return _dispatch(args)
    except TdemError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
    except NumericalError as exc:
        sys.stderr.write(f"error: numerical failure: {one_line(exc)}\n")
        return 1
    except KeyboardInterrupt:
        command = "run" if args is None else args.command     # no argument: the default run
        if command == "run":
            hint = "; resume with --resume"
        elif command == "calibrate" and not getattr(args, "no_cache", True):
            hint = "; rerun the same command to resume"
        else:
            hint = ""                   # nothing of a render or a report to resume
        sys.stderr.write(f"error: interrupted{hint}\n")
        return 130
    except Exception as exc:  # noqa: BLE001 - internal failure, one line unless debugging
        if os.environ.get("TDEM_DEBUG"):
            raise
        sys.stderr.write(f"error: internal failure: {type(exc).__name__}: {one_line(exc)} "
                         "(TDEM_DEBUG=1 shows the traceback)\n")
        return 1


def _dispatch(args) -> int:
    from .scene import load_scene
    if args is None:  # no argument: the default scene shipped in the package
        with resources.as_file(resources.files("tdem") / "scenes" / DEFAULT_SCENE) as path:
            return _run_default(load_scene(path))
    if args.command == "run":
        scene = load_scene(args.scene, allow_external=args.allow_external_files)
        return _run(scene, args.out, args.arch, args.max_events, args.resume, args.overwrite,
                    args.service_force)
    if args.command == "sweep":
        return _sweep(args)
    if args.command == "calibrate":
        return _calibrate(args)
    if args.command == "render":
        return _render(args)
    if args.command == "report":
        from .report_page import write_report
        print(write_report(Path(args.out), Path(args.output) if args.output else None))
        return 0
    parser().error("give a command: run, sweep, calibrate, render or report")
    return 2


def _run_default(scene) -> int:
    """`tdem` alone: the default scene into out/default/, resuming (or, once finished, just
    reporting) an earlier default run there, so that the command can be repeated."""
    from . import outdir
    from .run import default_out
    out = default_out(scene)
    state = outdir.folder_state(out)
    if (outdir.read_marker(out) or {}).get("scene") != scene.name:
        state = "other"                 # another scene's run: refused like any `tdem run`
    return _run(scene, None, "cpu", None, state in ("resumable", "finished"), state == "started")


def _run(scene, out, arch, max_events, resume, overwrite=False, service_force=None) -> int:
    from . import outdir
    from .run import FAILED_STOPS, FIRST_EVENT_HOOKS, default_out, end_text, run_scene, unwritable
    from .scene import with_service_force
    if service_force is not None:
        scene = with_service_force(scene, service_force)
    if resume and overwrite:
        raise TdemError("command line", "--overwrite", "give either --resume or --overwrite",
                        has_value=False)
    if out == "":
        raise TdemError("command line", "-o", "must name a folder", out)
    out = Path(out) if out is not None else default_out(scene)
    outdir.check(out, scene.name, "resume" if resume else "overwrite" if overwrite else "new")
    init_taichi(arch)
    hold, user_error = HeldWarnings(), False
    FIRST_EVENT_HOOKS.append(hold.release)
    try:
        summary = run_scene(scene, out, resume=resume, max_events=max_events, arch=arch,
                            overwrite=overwrite, progress="auto")
    except OSError as exc:                 # the output folder cannot be written (disk full, ...)
        user_error = True
        raise unwritable(exc, out) from None
    except TdemError:
        user_error = True
        raise
    finally:
        hold.close(drop=user_error)
        FIRST_EVENT_HOOKS.remove(hold.release)
    keys = ("scene", "particles", "beams", "events", "stop_reason", "peak_force", "peak_stress",
            "E_x", "nu_x")
    print(json.dumps({k: summary[k] for k in keys if k in summary}))
    if "events" in summary and summary.get("stop_reason") != "homogenized":
        print(f"{summary['scene']}: {end_text(summary)}")
    print(f"results in {out}/")
    if summary.get("stop_reason") == "displacement_limit":
        sys.stderr.write(f"warning: {one_line(out)}: the run ended after event {summary['events']}: "
                         f"{one_line(summary.get('stop_detail', ''))}; nothing breaks at a "
                         "displacement that small strains can describe\n")
    if summary.get("stop_reason") in FAILED_STOPS:
        sys.stderr.write(f"error: numerical failure: {one_line(out)}: the run stopped after event "
                         f"{summary['events']} ({summary['stop_reason']}: "
                         f"{one_line(summary.get('stop_detail', ''))}); only the results up to "
                         "that event are meaningful\n")
        return 1
    return 0


class Terminated(KeyboardInterrupt):
    """SIGTERM during a sweep: unwinds as a Ctrl-C does, so that the cluster closes its
    workers and releases what it holds (killed outright, it left the workers' semaphores to
    multiprocessing's tracker, which warned of them on stderr)."""


def _terminated(signum, frame):
    raise Terminated


def _sweep(args) -> int:
    from .scene import load_scene
    from .sweep import parse_seeds, run_sweep, seed_list, stats_lines, sweep_stats
    seeds = parse_seeds(args.seeds)
    if args.out == "":
        raise TdemError("command line", "-o", "must name a folder", args.out)
    out = Path(args.out) if args.out is not None else Path("out") / f"{load_scene(args.scene).name}-sweep"
    main_thread = threading.current_thread() is threading.main_thread()   # signals: only there
    previous = signal.signal(signal.SIGTERM, _terminated) if main_thread else None
    try:
        res = run_sweep(args.scene, seeds, out, workers=args.workers, scheduler=args.scheduler,
                        arch=args.arch)
    except Terminated:
        return 128 + signal.SIGTERM        # as a killed tdem run: silent, the folder resumable
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted; rerun the same command to resume\n")
        return 130
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    if res.refused:                    # every seed refused for bad input: the first one's line
        sys.stderr.write(f"error: {res.failed[min(res.failed)]}\n")
        return 2
    for seed in sorted(res.failed):
        sys.stderr.write(f"error: seed {seed}: {res.failed[seed]}\n")
    counted = [r["seed"] for r in res.rows]
    print(json.dumps({"seeds": len(seeds), "finished": len([s for s in seeds if s in counted]),
                      "failed": sorted(res.failed), "skipped": list(res.skipped),
                      "counted": counted}))
    if counted:
        kind = load_scene(args.scene).analysis.kind
        print(f"statistics over the {len(counted)} finished seeds in {out}: {seed_list(counted)}")
        for line in stats_lines(sweep_stats(res.rows), kind):
            print(f"  {line}")
    print(f"results in {out}/")
    if res.failed:                     # bad input only (seeds whose regions select nothing): 2
        return 2 if set(res.failed) <= res.bad_input else 1
    return 0


def _calibrate(args) -> int:
    from .calibrate import calibrate
    from .calibrate import MAX_SEEDS
    from .scene import MODULUS
    if not (math.isfinite(args.E) and args.E > 0):
        raise TdemError("command line", "--E", "must be finite and > 0", args.E)
    if not MODULUS[0] <= args.E <= MODULUS[1]:
        raise TdemError("command line", "--E", f"must be in [{MODULUS[0]:g}, {MODULUS[1]:g}] Pa",
                        args.E)
    if args.seed is not None and args.seed < 0:
        raise TdemError("command line", "--seed", "must be >= 0", args.seed)
    if args.seeds > MAX_SEEDS:
        raise TdemError("command line", "--seeds", f"must be at most {MAX_SEEDS} (one virtual "
                        "specimen each, all held in memory and tested at every step of the fit)",
                        args.seeds)
    if not -1 < args.nu < 0.5:
        raise TdemError("command line", "--nu", "must be in (-1, 0.5)", args.nu)
    if (args.ft is None) != (args.fc is None):
        flag = "--fc" if args.fc is None else "--ft"
        raise TdemError("command line", flag, "--ft and --fc go together", None, has_value=False)
    if args.cell is not None and not (math.isfinite(args.cell) and 1e-4 <= args.cell <= 10):
        raise TdemError("command line", "--cell", "must be a cell size in [1e-4, 10] m", args.cell)
    out = _calibration_out(args)
    if args.ft is None and (args.GF is not None or args.fc2c is not None or args.failure != "strain"):
        flag, value = next((f, v) for f, v in (("--GF", args.GF), ("--fc2c", args.fc2c),
                                               ("--failure", args.failure)) if v is not None)
        raise TdemError("command line", flag, "needs --ft and --fc (the strength fit)", value)
    if args.ft is not None:
        return _calibrate_strength(args, out)
    if out is not None:
        raise TdemError("command line", "-o", "a complete [concrete] table needs eps_cr and "
                        "theta_cr too: give --ft and --fc", str(out))
    cells = args.cells or (128 if args.dim == 2 else 15)
    if cells < 2:
        raise TdemError("command line", "--cells", "must be >= 2 (a virtual specimen needs two "
                        "grid layers per axis)", cells)
    seeds = [args.seed] if args.seed is not None else list(range(1, args.seeds + 1))
    _check_calibration_memory(args.dim, min(cells, 10**7) ** args.dim, len(seeds), "--cells",
                              f"{cells}^{args.dim} cells", cells)
    init_taichi(args.arch)
    with _calibration_progress() as progress:
        result = calibrate(args.dim, args.E, args.nu, cells, seeds, progress)
    _check_fitted(result, args.E)
    print(json.dumps(result))
    return 0


def _check_calibration_memory(dim: int, cells: int, seeds: int, flag: str, what: str,
                              value) -> None:
    """The fit holds one specimen of ``cells`` cells per seed (tdem.calibrate.SAMPLE_BYTES_PER_CELL)
    and tests one at a time (a run's memory_estimate): refused with the estimate beyond the
    memory limit (tdem.scene.memory_shortfall)."""
    from .calibrate import SAMPLE_BYTES_PER_CELL
    from .scene import memory_estimate, memory_shortfall
    need = memory_estimate(dim, cells) + seeds * SAMPLE_BYTES_PER_CELL[dim] * float(cells)
    short = memory_shortfall(need)
    if short:
        raise TdemError("command line", flag, f"{what} and {seeds} seeds need {short}", value)


def _numbers(value) -> list[float]:
    """Every number in a nested dict or list (a calibration's result)."""
    if isinstance(value, dict):
        return [x for v in value.values() for x in _numbers(v)]
    if isinstance(value, (list, tuple)):
        return [x for v in value for x in _numbers(v)]
    return [float(value)] if isinstance(value, (int, float)) and not isinstance(value, bool) else []


def _calibration_out(args) -> Path | None:
    """The -o file, checked before any work and again before the write: a new file in an
    existing writable folder, an earlier calibrate output (tdem.calibrate.is_calibrate_output),
    or with --overwrite any regular file; never a symbolic link (not even with --overwrite), a
    folder, a device, a FIFO or a socket. The write itself is atomic (a temporary file in the
    same folder, then os.replace), so the entry is replaced, never written through."""
    if args.out is None:
        return None
    from .calibrate import is_calibrate_output
    if not args.out or "\0" in args.out:
        raise TdemError("command line", "-o", "must name a file", args.out)
    out = Path(args.out)
    try:
        mode = os.lstat(out).st_mode
    except FileNotFoundError:
        mode = None
    except NotADirectoryError:
        raise TdemError("command line", "-o", "folder does not exist (a part of the path is "
                        "a file)", str(out.parent)) from None
    except OSError as exc:
        raise TdemError("command line", "-o", f"unusable path ({exc.strerror})", args.out) from None
    if mode is not None and stat.S_ISLNK(mode):
        raise TdemError("command line", "-o", "is a symbolic link: calibrate neither writes "
                        "through nor replaces links (name the file itself)", args.out)
    if mode is not None and stat.S_ISDIR(mode):
        raise TdemError("command line", "-o", "must name a file, not a folder", args.out)
    if mode is not None and not stat.S_ISREG(mode):
        raise TdemError("command line", "-o", "is not a regular file (a device, FIFO or "
                        "socket): calibrate writes regular files only", args.out)
    if mode is not None and not args.overwrite and not is_calibrate_output(out):
        raise TdemError("command line", "-o", "exists and is not an earlier tdem calibrate "
                        "output: replace it with --overwrite", args.out)
    if not out.parent.is_dir():
        raise TdemError("command line", "-o", "folder does not exist", str(out.parent))
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise TdemError("command line", "-o", "folder is not writable", str(out.parent))
    return out


def _test_cache(args) -> Path | None:
    """The folder of finished virtual tests (tdem.testcache), or None with --no-cache or when it
    cannot be made (then a warning: a killed fit would start again)."""
    from .testcache import default_directory
    if args.no_cache:
        return None
    folder = Path(args.cache) if args.cache else default_directory()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if not os.access(folder, os.W_OK | os.X_OK):
            raise PermissionError(13, "Permission denied")
    except OSError as exc:
        _warn(f"the virtual tests are not cached: {folder}: {exc.strerror or exc} (a killed "
              "fit will start again; --cache DIR names another folder)")
        return None
    return folder


def _check_fitted(result: dict, e_target: float) -> None:
    """A fitted E_b that a scene would refuse is a target out of reach (exit 2); a non-finite
    value is a numerical failure."""
    from .scene import MODULUS
    if not all(math.isfinite(v) for v in _numbers(result)):
        raise NumericalError(f"calibration gave a non-finite value: {result}")
    if not MODULUS[0] <= result["E_b"] <= MODULUS[1]:
        raise TdemError("command line", "--E", f"out of reach: the fitted E_b = {result['E_b']:.4g} Pa "
                        f"is outside the range a scene accepts, [{MODULUS[0]:g}, {MODULUS[1]:g}] Pa",
                        e_target)


FC2C_RANGE = (1.0, 2.0)      # --fc2c / --fc accepted (Kupfer: 1.16 at equal stresses)


def _calibrate_strength(args, out: Path | None) -> int:
    from .calibrate import concrete_toml, fit, ratio_warning, spread_warning
    from .testcache import caching
    from . import io
    for flag, value in (("--ft", args.ft), ("--fc", args.fc)):
        if not (math.isfinite(value) and 1e3 <= value <= 1e9):
            raise TdemError("command line", flag, "must be a strength in [1e3, 1e9] Pa", value)
    if args.GF is not None and not (math.isfinite(args.GF) and 1.0 <= args.GF <= 1e4):
        raise TdemError("command line", "--GF", "must be a fracture energy in [1, 1e4] J/m^2", args.GF)
    if args.fc2c is not None:
        if args.failure != "traction":
            raise TdemError("command line", "--fc2c", "fits the facet law's cap: it needs --failure "
                            "traction", args.fc2c)
        lo, hi = FC2C_RANGE
        if not (math.isfinite(args.fc2c) and lo * args.fc <= args.fc2c <= hi * args.fc):
            raise TdemError("command line", "--fc2c", f"must be {lo:g} to {hi:g} times --fc (an "
                            "equibiaxial compressive strength)", args.fc2c)
    if args.cells is not None and not 2 <= args.cells <= 64:
        raise TdemError("command line", "--cells", "must be in [2, 64] for a strength prism", args.cells)
    if args.seed is not None:
        raise TdemError("command line", "--seed", "the strength fit runs on seeds 1..N: give --seeds",
                        args.seed)
    from .calibrate import STRENGTH_CELLS
    n = args.cells or STRENGTH_CELLS[args.dim]
    _check_calibration_memory(args.dim, 2 * n ** args.dim, args.seeds, "--cells" if args.cells
                              else "--seeds", f"a prism of 2 x {n}^{args.dim} cells",
                              args.cells or args.seeds)
    _warn(ratio_warning(args.ft, args.fc))
    init_taichi(args.arch)
    h = args.cell if args.cell is not None else 0.01
    t0 = time.perf_counter()
    with _calibration_progress() as progress, caching(_test_cache(args)) as reads:
        if args.failure == "traction":      # the facet law's strengths from f_t and f_c
            from .traction_fit import identify
            result = {**identify(args.dim, args.E, args.nu, args.ft, args.fc, h, args.cells,
                                 args.seeds, progress, fc2c=args.fc2c, gf=args.GF),
                      "failure": "traction"}
        else:
            result = fit(args.dim, args.E, args.nu, args.ft, args.fc, h, args.cells, args.seeds,
                         progress, args.GF)
    # a resumed fit's whole cost: the tests read from the cache at what they cost when they ran
    result["seconds"] = time.perf_counter() - t0 + reads.seconds
    result["cached_tests"] = reads.tests
    _check_fitted(result, args.E)
    for text in result.get("warnings", []) + [spread_warning(result)]:
        _warn(text)
    if out is not None:
        out = _calibration_out(args)        # the file may have changed during the fit
        try:
            io.atomic_write(out, concrete_toml(result, "tdem " + shlex.join(args.argv)))
        except OSError as exc:
            raise _unwritable(exc, out) from None
    print(json.dumps(result))
    return 0


def _warn(text: str | None) -> None:
    """One line ``warning: ...`` on stderr (calibrate's guards)."""
    if text:
        sys.stderr.write(f"warning: {text}\n")
        sys.stderr.flush()


@contextlib.contextmanager
def _calibration_progress():
    """calibrate's progress (tdem.run.progress_style): on a terminal a tqdm bar over the virtual
    tests with the latest one's result, otherwise one line on stderr per test with the
    seconds since the start; None with CI set. The bar is closed when the fit ends."""
    from .run import progress_style
    style, t0 = progress_style("auto"), time.perf_counter()
    if style != "bar":
        def line(text: str) -> None:
            sys.stderr.write(f"calibrate: {text} ({time.perf_counter() - t0:.0f} s)\n")
            sys.stderr.flush()
        yield line if style == "lines" else None
        return
    from tqdm import tqdm
    with tqdm(unit="test", desc="calibrate", dynamic_ncols=True, file=sys.stderr) as bar:
        def report(text: str) -> None:
            bar.update(1)
            bar.set_postfix_str(text)
        yield report


def _unwritable(exc: OSError, path: Path) -> TdemError:
    return TdemError("command line", "-o", f"cannot write ({exc.strerror or exc})", str(path))


def _render_target(text: str) -> Path:
    """render's -o: a .png file whose folder exists (or can be made) and is writable."""
    png = Path(text)
    if not text or png.is_dir() or png.suffix.lower() != ".png":
        raise TdemError("command line", "-o", "must name a .png file", text)
    parent = next((p for p in png.absolute().parents if p.exists()), None)
    if parent is None or not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise TdemError("command line", "-o", "folder is not writable", str(png.parent))
    from .figures import is_own_png
    if png.exists() and not is_own_png(png):
        raise TdemError("command line", "-o", "exists and is not a tdem picture: tdem replaces "
                        "only its own pictures", text)
    return png


def _render(args) -> int:
    from . import outdir
    from .render import render_run
    out = Path(args.out)
    if not (out / "lattice.npz").is_file():
        raise TdemError("command line", "OUT", "not a tdem run folder (no lattice.npz)", str(out))
    png = _render_target(args.png) if args.png is not None else None
    if png is None and (out / "renders").is_symlink():
        raise TdemError(str(out / "renders"), "OUT", "is a symbolic link: tdem neither writes nor "
                        "deletes through links", os.readlink(out / "renders"))
    if png is None and (pid := outdir.holder(out)) is not None:
        who = f"pid {pid}" if pid else "a process"
        raise TdemError(str(out), "OUT", f"a tdem run ({who}) is writing into this folder: "
                        "render it when the run ends, or give -o FILE.png", str(out))
    try:
        paths = render_run(out, event=args.event, png=png)
    except (KeyError, ValueError, IndexError) as exc:
        raise TdemError(str(out), "", f"damaged run files ({type(exc).__name__}: {exc})",
                        has_value=False) from None
    except OSError as exc:
        raise _unwritable(exc, png or out / "renders") from None
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
