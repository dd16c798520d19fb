"""Statistics over mesh realizations: one run of a scene per seed on dask.distributed.

Layout of a sweep folder ``OUT``::

    OUT/scene.toml        the scene file's bytes (a rerun must name the same scene)
    OUT/seed-<s>/         what ``tdem run`` writes for the scene with ``seed = s``
    OUT/sweep.csv         one row per finished seed folder in OUT (the seeds of this command
                          and those an earlier sweep of the same scene finished there):
                          ``seed``, every scalar field of its summary.json, and ``cracks``
                          (every macro-crack of cracks.csv) for fracture runs
    OUT/sweep.json        per column of sweep.csv: mean, sd (sample, ddof = 1), min, max, n
                          (nulls and n = 0 for a column of texts or flags)
    OUT/sweep.png         distributions of the fields that matter for the scene's kind

Each seed is a dask task that decides for itself what to do with its folder: nothing when
its write-out finished (tdem.outdir.folder_state), ``--resume`` when a checkpoint is there,
``--overwrite`` of a run killed before its first checkpoint, a fresh run otherwise.
So a rerun of the same command, a task rescheduled after its worker died, and a sweep whose client
was killed all end in the same files. The tasks run in persistent single-threaded worker
processes (Taichi is initialised once per worker); tools/bench/bench_sweep.py measured this against a
``tdem run`` subprocess per task (docs/sweep-benchmark.md).

Thread settings: ``OUT/seed-<s>/`` is byte-identical to ``tdem run`` of the scene with
``seed = s`` run with the BLAS thread variables (THREAD_VARS: OMP_NUM_THREADS, MKL_NUM_THREADS,
OPENBLAS_NUM_THREADS) of the worker that ran the seed. CHOLMOD's factor depends in its last bits
on the BLAS thread count, and a run takes the count its environment gives. A LocalCluster's
workers (no ``--scheduler``) get the caller's values, dask's limits left out
(``_spawn_environ``): a seed equals ``tdem run`` in the same shell. Workers of ``dask worker``
and dask-jobqueue get dask's ``distributed.nanny.pre-spawn-environ``, which sets all three to 1
over the shell's values: a seed equals ``OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
OPENBLAS_NUM_THREADS=1 tdem run``. TDEM_SOLVER_THREADS changes no bit.
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import fcntl
import io as _stdio
import json
import logging
import math
import os
import re
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

from . import io, outdir
from .errors import NumericalError, TdemError, one_line
from .scene import SEED_MAX, Scene, load_scene

log = logging.getLogger(__name__)

DIGEST = ".sweep-digest"                                  # the swept scene's digest
TIMING_FIELDS = ("wall_seconds", "seconds_per_event", "timers")   # differ between identical runs
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
CONNECT_TIMEOUT = 5.0                                     # s, for --scheduler
PLOT_FIELDS = {"fracture": ("peak_force", "engineering_cracks", "crack_spacing", "peak_stress",
                            "strain_at_peak", "E", "nu", "fracture_energy"),
               "homogenize": ("E_x", "E_y", "E_z", "nu_x", "nu_y", "nu_z"),
               "uniaxial": ("peak_stress", "strain_at_peak", "E", "nu", "fracture_energy",
                            "cracks")}
UNITS = {"peak_force": "N", "E": "Pa", "peak_stress": "Pa", "fracture_energy": "J/m^2",
         "crack_spacing": "m"}
# field -> (scale, unit) of the statistics the command prints: engineering units
PRINT_UNITS = {"peak_force": (1e-3, "kN"), "displacement_at_peak": (1e3, "mm"),
               "peak_stress": (1e-6, "MPa"), "strain_at_peak": (1e3, "per mille"),
               "E": (1e-9, "GPa"), "E_x": (1e-9, "GPa"), "E_y": (1e-9, "GPa"),
               "E_z": (1e-9, "GPa"), "fracture_energy": (1.0, "J/m^2"),
               "crack_spacing": (1e3, "mm"), "crack_width_face_max": (1e3, "mm"),
               "crack_width_bar_max": (1e3, "mm")}
PRINT_FIELDS = {"fracture": ("peak_force", "displacement_at_peak", "events", "engineering_cracks",
                             "crack_spacing", "crack_width_face_max"),
                "homogenize": ("E_x", "E_y", "E_z", "nu_x", "nu_y", "nu_z"),
                "uniaxial": ("peak_stress", "strain_at_peak", "E", "nu", "fracture_energy")}
_TEMP = re.compile(r"^\..+\.[a-z0-9_]{8}$")          # io.atomic_write's mkstemp names
_RUN_LOCK = threading.Lock()                          # one tdem run per worker process at a time
_TAICHI: list[str] = []                               # the arch this process initialised
MAX_SEEDS = 100_000                                   # one sweep's folders and rows


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """What a sweep produced: rows of sweep.csv (seed order: every finished seed folder of the
    sweep folder), the seeds that failed and, of those, the ones refused for bad input (an
    exit-2 error of `tdem run`), and the requested seeds that were finished already."""
    rows: list[dict]
    failed: dict[int, str]
    out: Path
    bad_input: frozenset[int] = frozenset()
    refused: bool = False           # every seed of a new sweep refused: nothing left, exit 2
    skipped: tuple[int, ...] = ()


# ------------------------------------------------------------------ arguments
def parse_seeds(text: str) -> list[int]:
    """``"A-B"`` (inclusive, A <= B) or ``"A,B,C"`` -> seeds; TdemError (exit 2) otherwise."""
    text = text.strip()
    m = re.fullmatch(r"([0-9]+)\s*-\s*([0-9]+)", text)
    if m:
        a, b = int(m[1]), int(m[2])
        if a > b:
            raise TdemError("command line", "--seeds", "empty range (A-B needs A <= B)", text)
        seeds = range(a, b + 1)
    else:
        parts = [p.strip() for p in text.split(",")]
        if not text or not all(re.fullmatch(r"[0-9]+", p) for p in parts):
            raise TdemError("command line", "--seeds", "must be A-B or A,B,C with integers >= 0", text)
        seeds = [int(p) for p in parts]
        if len(set(seeds)) != len(seeds):
            raise TdemError("command line", "--seeds", "repeats a seed", text)
    if len(seeds) > MAX_SEEDS:
        raise TdemError("command line", "--seeds", f"more than {MAX_SEEDS} seeds", text)
    if max(seeds) > SEED_MAX:
        raise TdemError("command line", "--seeds", f"seeds must be in [0, {SEED_MAX}]", text)
    return list(seeds)


def seed_scene(scene: Scene, seed: int) -> Scene:
    """The scene with ``seed = seed``: the digest stays, it leaves the seed out (a checkpoint
    records its seed beside it), so the folder is what `tdem run` writes for that seed."""
    return dataclasses.replace(scene, seed=seed)


def seed_dir(out: Path, seed: int) -> Path:
    return Path(out) / f"seed-{seed}"


# ------------------------------------------------------------------ the task (on a worker)
def run_seed(scene_path: str, digest: str, seed: int, out: str, arch: str = "cpu") -> dict:
    """Run (or finish, or skip) one seed into ``out/seed-<seed>/``; the dask task.

    Never raises for a failing run: returns ``{"seed", "error"}`` with the one-line error (and
    ``"bad_input": True`` for what `tdem run` refuses with exit 2), or
    ``{"seed", "events", "skipped"}``. Holds a process-wide lock, so a worker
    with several threads still runs one seed at a time (Taichi and CHOLMOD state are global).
    """
    with _RUN_LOCK, contextlib.redirect_stderr(_stdio.StringIO()):   # no per-run tqdm bar
        try:
            _init_taichi(arch)
            scene = load_scene(scene_path)
            if scene.digest != digest:
                raise TdemError(scene_path, "", "the scene file changed during the sweep",
                                has_value=False)
            with _seed_lock(Path(out), seed):
                return {"seed": seed, **_run_folder(seed_scene(scene, seed),
                                                     seed_dir(Path(out), seed), arch)}
        except TdemError as exc:
            return {"seed": seed, "error": one_line(exc), "bad_input": True}
        except NumericalError as exc:
            return {"seed": seed, "error": one_line(exc)}
        except Exception as exc:  # noqa: BLE001 - reported per seed, the others go on
            return {"seed": seed, "error": f"internal failure: {type(exc).__name__}: "
                                           f"{one_line(exc)}"}


@contextlib.contextmanager
def _seed_lock(out: Path, seed: int) -> Iterator[None]:
    """Wait for any other task on this seed: on an existing cluster, a task of a killed client
    runs on to its end (a thread cannot be stopped); its rerun then waits and finds it done."""
    with open(out / f".seed-{seed}.lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        yield


def _init_taichi(arch: str) -> None:
    """ti.init once per worker process, through the command line's own initialiser."""
    if not _TAICHI:
        from .backend import init_taichi
        init_taichi(arch)
        _TAICHI.append(arch)


def _run_folder(scene: Scene, folder: Path, arch: str) -> dict:
    """Skip a finished folder, resume one with a checkpoint (or whose write-out was cut short),
    start the others afresh (tdem.outdir.folder_state)."""
    from .run import run_scene
    state = outdir.folder_state(folder)
    if state == "finished":
        events = json.loads((folder / "summary.json").read_text())["events"]
        return {"events": events, "skipped": True}
    _drop_temp_files(folder)
    summary = run_scene(scene, folder, resume=state == "resumable", overwrite=state == "started",
                        arch=arch)
    return {"events": summary["events"], "skipped": False}


def _drop_temp_files(folder: Path) -> None:
    """Remove the temporary files of atomic writes that a killed process left behind."""
    if folder.is_dir():
        for f in folder.rglob(".*"):
            if f.is_file() and _TEMP.match(f.name):
                f.unlink()


# ------------------------------------------------------------------ the client
def run_sweep(scene_path: str | Path, seeds: Sequence[int], out: str | Path,
              workers: int | None = None, scheduler: str | None = None, arch: str = "cpu",
              progress: bool | None = None, task: Callable | None = None) -> SweepResult:
    """Run ``scene_path`` once per seed on dask.distributed and write the sweep files.

    Parameters
    ----------
    scene_path : the scene file (read by the workers too: a shared file system beyond one host).
    seeds : distinct seeds >= 0.
    out : the sweep folder.
    workers : K single-threaded worker processes of a LocalCluster (default: the core count).
    scheduler : address of an existing dask scheduler instead (``tcp://host:8786``).
    progress : one bar over the sweep; default: only when stderr is a terminal and not in CI.
    task : the function each seed runs on a worker, by default :func:`run_seed`
        (tools/bench/bench_sweep.py passes a variant).

    Returns
    -------
    SweepResult with the rows of sweep.csv and the one-line error of each failed seed.
    """
    scene = load_scene(scene_path)
    _check_args(seeds, workers, scheduler)
    out = Path(out)
    _check_out(out, scene)                      # before the cluster: nothing written on a refusal
    todo = [s for s in seeds if outdir.folder_state(seed_dir(out, s)) != "finished"]
    skipped = tuple(s for s in seeds if s not in todo)
    style = _want_bar(progress)
    start = f"sweep: {len(seeds)} seeds, {len(todo)} to run" + (
        f"; finished already, skipped: {seed_list(skipped)}" if skipped else "")
    if not todo:                                # a finished sweep: no cluster needed
        with _claim(out, scene):
            if style:
                _say(start)
            rows = finish_sweep(str(out), list(seeds), scene.analysis.kind)
            return SweepResult(rows, {}, out, skipped=skipped)
    fresh = not out.exists() or not any(out.iterdir())
    with _client(workers, scheduler) as client, _claim(out, scene):
        if style:
            _say(start)
        failed, bad = _execute(client, task or run_seed, scene, todo, out, arch, style)
        refused = fresh and bool(failed) and set(failed) == set(bad) == set(todo)
        # on a worker, which has matplotlib imported already; no finished seed: the files of an
        # earlier sweep in the folder stay as they are
        done = [x for x in seeds if x not in failed]
        rows = [] if refused or not done else client.submit(
            finish_sweep, str(out.resolve()), list(seeds), scene.analysis.kind, pure=False).result()
    if refused:                                 # bad input for every seed: leave nothing
        _unclaim(out)
    return SweepResult(rows, failed, out, frozenset(bad), refused, skipped)


def seed_list(seeds) -> str:
    """Seeds as ranges: 1-6, 9."""
    seeds, parts = sorted(seeds), []
    for s in seeds:
        if parts and s == parts[-1][1] + 1:
            parts[-1][1] = s
        else:
            parts.append([s, s])
    return ", ".join(f"{a}-{b}" if b > a + 1 else f"{a}, {b}" if b > a else f"{a}" for a, b in parts)


def _say(text: str) -> None:
    sys.stderr.write(text + "\n")
    sys.stderr.flush()


def folder_seeds(out: Path) -> list[int]:
    """The seeds of the seed-<s> folders in a sweep folder, ascending."""
    found = (re.fullmatch(r"seed-([0-9]+)", p.name) for p in Path(out).glob("seed-*"))
    return sorted(int(m[1]) for m in found if m and int(m[1]) <= SEED_MAX)


def finish_sweep(out: str, seeds: list[int], kind: str) -> list[dict]:
    """The task that writes sweep.csv, sweep.json and sweep.png from the seeds' folders: every
    finished seed folder of ``out``, ``seeds`` (this command's) and those an earlier sweep of
    the same scene left there (the folder's scene digest guarantees the scene)."""
    every = sorted(set(seeds) | set(folder_seeds(Path(out))))
    rows = sweep_rows(Path(out), every, kind)
    write_sweep(Path(out), rows, kind)
    return rows


def _check_args(seeds: Sequence[int], workers: int | None, scheduler: str | None) -> None:
    if not seeds:
        raise TdemError("command line", "--seeds", "no seed given", list(seeds))
    if any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise TdemError("command line", "--seeds", "must be distinct integers >= 0", list(seeds))
    if workers is not None and workers < 1:
        raise TdemError("command line", "--workers", "must be >= 1", workers)
    if workers is not None and workers > max_workers():
        raise TdemError("command line", "--workers", f"at most {max_workers()} on this machine "
                        "(4 per core, at least 64): more processes only wait for the cores", workers)
    if workers is not None and scheduler is not None:
        raise TdemError("command line", "--scheduler", "give --workers or --scheduler, not both",
                        scheduler)


def max_workers() -> int:
    return max(64, 4 * (os.cpu_count() or 1))


def _check_out(out: Path, scene: Scene) -> None:
    """``out`` must be missing (with a writable folder to make it in), empty, or a sweep
    folder of this very scene file."""
    try:
        _check_folder(out, scene)
    except (OSError, ValueError) as exc:          # a NUL byte, a name too long, no access
        raise TdemError(str(out), "-o", f"unusable output path ({exc})", str(out)) from None


def _check_folder(out: Path, scene: Scene) -> None:
    if not out.exists():
        outdir.check_creatable(out)
        return
    if not out.is_dir():
        raise TdemError(str(out), "OUT", "not a folder", str(out))
    record = out / DIGEST
    if record.is_file():
        if record.read_text().strip() != scene.digest:
            raise TdemError(str(out), "OUT", "holds a sweep of another scene (or the scene file "
                            "or a file it reads changed)", str(scene.path))
    elif out.is_dir() and any(p.name != ".sweep.lock" for p in out.iterdir()):
        raise TdemError(str(out), "OUT", "not empty and not a tdem sweep folder", str(out))


@contextlib.contextmanager
def _claim(out: Path, scene: Scene) -> Iterator[None]:
    """Own ``out`` for the sweep: create it, lock it (flock), record the scene file and its
    digest (tdem.scene: its content and the files it reads, the seed apart)."""
    record = out / "scene.toml"
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = open(out / ".sweep.lock", "a")
    except OSError as exc:                        # /proc, a read-only file system, ...
        raise TdemError(str(out), "-o", f"cannot create the sweep folder ({exc.strerror})",
                        str(out)) from None
    with lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise TdemError(str(out), "OUT", "another tdem sweep is writing into this folder",
                            str(out)) from None
        if not record.is_file():
            io.atomic_write(record, Path(scene.path).read_bytes())
            io.atomic_write(out / DIGEST, scene.digest + "\n")
        yield


def _unclaim(out: Path) -> None:
    """Remove what ``_claim`` wrote into a sweep folder it created, and the folder once empty
    (each refused seed's run removed its own files)."""
    for name in ("scene.toml", DIGEST, ".sweep.lock"):
        (out / name).unlink(missing_ok=True)
    for f in out.glob(".seed-*.lock"):
        f.unlink()
    for d in out.glob("seed-*"):
        with contextlib.suppress(OSError):
            d.rmdir()
    with contextlib.suppress(OSError):
        out.rmdir()


@contextlib.contextmanager
def _client(workers: int | None, scheduler: str | None):
    """A dask Client on a new LocalCluster, or connected to ``scheduler`` (short timeout)."""
    import dask
    from distributed import Client, LocalCluster
    if not log.isEnabledFor(logging.INFO):      # the in-process scheduler's INFO lines
        logging.getLogger("distributed").setLevel(logging.WARNING)
    if scheduler is not None:
        with _connect(scheduler) as client:
            if not client.scheduler_info().get("workers"):
                log.warning("the scheduler at %s has no workers yet: the seeds wait for them",
                            scheduler)
            yield client
        return
    k = workers or os.cpu_count() or 1
    with _quiet_distributed(), _environ_kept():
        with dask.config.set({"distributed.nanny.pre-spawn-environ": _spawn_environ(k)}), \
                warnings.catch_warnings(), _workers_ignore_ctrl_c() as came:
            # its HTTP server moves to a free port when 8787 is taken (another sweep): no news
            warnings.filterwarnings("ignore", message="Port .* is already in use",
                                    category=UserWarning)
            cluster = LocalCluster(n_workers=k, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
        with cluster, Client(cluster) as client:
            try:
                came.release()          # a Ctrl-C while it started: the cluster closes under it
                yield client
            except KeyboardInterrupt:   # the cluster closes under an interrupt: no news either
                logging.getLogger("distributed").setLevel(logging.CRITICAL + 1)
                raise


class _Held(list):
    """The signals that came while the cluster started, as (handler, its arguments)."""

    def release(self) -> None:
        """Handle them now, as this process would have when they came."""
        held, self[:] = list(self), []
        for handler, args in held:
            handler(*args)


@contextlib.contextmanager
def _workers_ignore_ctrl_c() -> Iterator[_Held]:
    """SIGINT blocked in this thread while the LocalCluster spawns its worker processes: the
    threads that start them are made here and take this thread's signal mask, and a process
    keeps its mask across exec, so the workers never see a Ctrl-C (which a terminal sends to the
    whole process group; they would each print tracebacks of their own), nor do workers that
    dask restarts later (the nannies' threads keep the mask). A Ctrl-C or a SIGTERM
    that comes while the cluster starts (dask, interrupted half way, printed tracebacks of its
    own) is held: the caller releases it once the cluster is whole and closes under it, or it
    is handled as the context ends, in place of whatever the start raised. Outside the main
    thread (no signals there) nothing changes."""
    import signal
    import threading
    from multiprocessing import resource_tracker
    came = _Held()
    if threading.current_thread() is not threading.main_thread():
        yield came
        return
    # multiprocessing's resource tracker, started by the first worker's spawn, would unblock
    # SIGINT in the thread that starts the workers (bpo-33613): started here, before the block
    resource_tracker.ensure_running()
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    for sig, handler in handlers.items():
        if callable(handler):           # an ignored or default signal stays so
            signal.signal(sig, lambda *a, h=handler: came.append((h, a)))
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    failed = True
    try:
        yield came
        failed = False
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)    # a Ctrl-C pending here comes now,
        for sig, handler in handlers.items():               # and signal.signal takes it first
            if callable(handler):
                signal.signal(sig, handler)
        if failed:                      # the start failed, or a signal came: handled now
            came.release()              # (its workers, killed by the same signal, never came)


@contextlib.contextmanager
def _environ_kept() -> Iterator[None]:
    """This process's environment as it was, once the cluster is gone: a Nanny writes the
    workers' variables (dask's ``pre-spawn-environ``: OMP_NUM_THREADS=1 and the like, or
    TDEM_SOLVER_THREADS) into ``os.environ`` of the process that starts them, so every later
    subprocess of the caller (a ``tdem run`` it starts, with other BLAS threads and so other
    last bits) would inherit them."""
    saved = dict(os.environ)
    try:
        yield
    finally:
        for key in set(os.environ) - set(saved):
            del os.environ[key]
        for key, value in saved.items():
            if os.environ.get(key) != value:
                os.environ[key] = value


@contextlib.contextmanager
def _quiet_distributed() -> Iterator[None]:
    """distributed's loggers at ERROR while a LocalCluster lives, its start and close included
    (unless tdem's own log shows INFO): their warnings, such as a worker process that is slow to
    stop on a loaded machine and is killed, are no news to a sweep, whose own lines report each
    seed that fails. LocalCluster's ``silence_logs`` quiets only handlers of the "distributed"
    logger, which it has none of once the command line has configured logging. Errors show."""
    logger = logging.getLogger("distributed")
    level = logger.level
    if not log.isEnabledFor(logging.INFO):
        logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def _connect(scheduler: str):
    """A Client of the dask scheduler at ``scheduler``, within CONNECT_TIMEOUT seconds, or a
    TdemError naming --scheduler and the address (exit 2).

    dask's connect bounds the TCP connection but not the handshake after it: a port that
    accepts connections and does not speak dask's protocol (an HTTP server) would keep it
    waiting for ever. The handshake is tried first, in a thread of its own with its own event
    loop, bounded by CONNECT_TIMEOUT; then the Client connects with that timeout."""
    from distributed import Client
    from distributed.comm import parse_address
    from distributed.security import Security
    args = Security().get_connection_args("client")
    try:
        scheme = parse_address(scheduler)[0]
    except (ValueError, TypeError) as exc:
        raise _unreachable(scheduler, f"not a dask address ({one_line(exc)})") from None
    if scheme == "tls" and args.get("ssl_context") is None:
        raise _unreachable(scheduler, "the tls scheme needs certificates, and dask's "
                           "distributed.comm.tls configuration names none")
    timeout = CONNECT_TIMEOUT
    try:
        _handshake(scheduler, timeout, args)
        return Client(scheduler, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise _unreachable(scheduler, f"no dask scheduler answers within {timeout:g} s "
                           f"({type(exc).__name__}: nothing listens there, or what listens "
                           "does not speak dask's protocol)") from None
    except Exception as exc:  # noqa: BLE001 - a scheme dask cannot use here (ucx without ucxx)
        raise _unreachable(scheduler, f"dask cannot connect ({type(exc).__name__}: "
                           f"{one_line(exc)})") from None


def _handshake(address: str, timeout: float, connection_args: dict) -> None:
    """Open and close one dask comm to ``address``, handshake included, within ``timeout`` s
    (TimeoutError beyond)."""
    import asyncio
    from concurrent.futures import ThreadPoolExecutor
    from distributed.comm import connect

    async def probe():
        comm = await asyncio.wait_for(connect(address, timeout=timeout, **connection_args),
                                      timeout)
        await comm.close()

    with ThreadPoolExecutor(1, thread_name_prefix="tdem-connect") as pool:
        pool.submit(asyncio.run, probe()).result()


def _unreachable(scheduler: str, message: str) -> TdemError:
    return TdemError("command line", "--scheduler", message, scheduler)


def _spawn_environ(workers: int = 1) -> dict:
    """Dask's environment for new workers without its thread limits (OMP/MKL/OPENBLAS = 1):
    CHOLMOD's last bits depend on the BLAS thread count, and a seed must give what a plain
    ``tdem run`` in the caller's environment gives. Where the workers fill the cores, the
    solver's own second thread (tdem.solver, SOLVER_THREADS_VAR: bitwise the same results)
    is left off, so that no worker's threads wait on a core another worker holds."""
    import dask
    from .solver import SOLVER_THREADS_VAR
    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    env = {k: v for k, v in env.items() if k not in THREAD_VARS}
    if 2 * workers > (os.cpu_count() or 1):
        env[SOLVER_THREADS_VAR] = "1"
    return env


def _want_bar(progress: bool | str | None) -> str | bool:
    """The sweep's progress: "bar" on a terminal, "lines" otherwise (a pipe, a log file),
    False with CI set; ``progress`` True is a bar, False nothing, "bar" or "lines" as named."""
    if progress is not None:
        return "bar" if progress is True else progress
    if os.environ.get("CI"):
        return False
    return "bar" if sys.stderr.isatty() else "lines"


def _execute(client, task: Callable, scene: Scene, seeds: list[int], out: Path, arch: str,
             bar: str | bool) -> tuple[dict[int, str], list[int]]:
    """Submit one task per seed, follow them to the end; returns ({seed: error line}, the
    failed seeds refused for bad input)."""
    futures = {client.submit(task, str(Path(scene.path).resolve()), scene.digest, s,
                             str(out.resolve()), arch, pure=False,
                             key=f"tdem-seed-{s}-{os.urandom(4).hex()}"): s for s in seeds}
    failed: dict[int, str] = {}
    bad: list[int] = []
    with _Progress(out, seeds, bar, scene.output.every) as prog:
        for fut, seed in _as_completed(futures, prog.poll_seconds):
            if fut is None:
                prog.refresh()
                continue
            result = _outcome(fut, seed)
            if "error" in result:
                failed[seed] = result["error"]
                if result.get("bad_input"):
                    bad.append(seed)
            prog.done(seed, result.get("error"))
    return failed, bad


def _as_completed(futures: dict, poll: float | None) -> Iterator:
    """(future, seed) as the tasks end; (None, None) every ``poll`` seconds meanwhile."""
    from distributed import wait
    pending = set(futures)
    while pending:
        try:
            done, pending = wait(pending, timeout=poll, return_when="FIRST_COMPLETED")
        except TimeoutError:
            yield None, None
            continue
        for fut in done:
            yield fut, futures[fut]


def _outcome(fut, seed: int) -> dict:
    """A task's result dict; a task lost with its workers (KilledWorker) becomes an error."""
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 - e.g. distributed.KilledWorker
        return {"seed": seed, "error": f"task lost: {type(exc).__name__}: {one_line(exc)}"}


class _Progress:
    """The sweep's progress: one tqdm bar (seeds done, events per second, ETA), or in "lines"
    one line on stderr per finished seed and one whenever the seeds have recorded ``every``
    more events. Events are read from the seeds' checkpoints (their ``events`` entry) while
    they run, so the rate moves between seeds."""

    def __init__(self, out: Path, seeds: list[int], show: bool | str, every: int = 50):
        self.out, self.running, self.total = out, set(seeds), len(seeds)
        self.finished_events, self.bar, self.every = 0, None, every
        self.lines = show == "lines"
        self.poll_seconds = (2.0 if self.lines else 1.0) if show else None
        self.start = self.last = self._events() if show else 0
        self.t0 = time.perf_counter()
        if show and not self.lines:
            from tqdm import tqdm
            self.bar = tqdm(total=len(seeds), unit="seed", dynamic_ncols=True, file=sys.stderr)

    def _events(self) -> int:
        """Events recorded so far by the seeds of this sweep (finished ones included)."""
        return self.finished_events + sum(_checkpoint_events(seed_dir(self.out, s))
                                          for s in self.running)

    def _rate(self, events: int) -> float:
        return (events - self.start) / max(time.perf_counter() - self.t0, 1e-9)

    def refresh(self) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(f"{self._rate(self._events()):.3g} ev/s", refresh=False)
            self.bar.refresh()
        elif self.lines and (events := self._events()) >= self.last + self.every:
            self.last = events
            _say(f"sweep: {self.total - len(self.running)} of {self.total} seeds done, "
                 f"{events - self.start} events, {self._rate(events):.4g} events/s")

    def done(self, seed: int, error: str | None = None) -> None:
        if self.bar is None and not self.lines:
            return
        self.running.discard(seed)
        self.finished_events += _summary_events(seed_dir(self.out, seed))
        if self.lines:
            _say(f"sweep: seed {seed} " + (f"failed ({self.total - len(self.running)} of "
                                           f"{self.total})" if error else
                                           f"finished: {_seed_text(seed_dir(self.out, seed))} "
                                           f"({self.total - len(self.running)} of {self.total})"))
        self.refresh()
        if self.bar is not None:
            self.bar.update(1)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.close()


def _seed_text(folder: Path) -> str:
    """A finished seed in engineering units (tdem.run.end_text)."""
    from .run import end_text
    try:
        return end_text(json.loads((folder / "summary.json").read_text()))
    except (OSError, KeyError, ValueError, TypeError):
        return "no summary"


def _checkpoint_events(folder: Path) -> int:
    try:
        with np.load(folder / "checkpoint.npz", allow_pickle=False) as ck:
            return int(ck["events"])
    except (OSError, KeyError, ValueError):     # none yet, or being replaced
        return 0


def _summary_events(folder: Path) -> int:
    try:
        return int(json.loads((folder / "summary.json").read_text())["events"])
    except (OSError, KeyError, ValueError):     # a failed seed
        return _checkpoint_events(folder)


# ------------------------------------------------------------------ sweep files
def sweep_rows(out: Path, seeds: Sequence[int], kind: str) -> list[dict]:
    """One row per seed with a summary.json: seed, its scalar fields (timings included, as
    the user guide promises: they are the only columns that differ between a sweep and its rerun),
    cracks."""
    rows = []
    for s in seeds:
        folder = seed_dir(out, s)
        if outdir.folder_state(folder) != "finished":
            continue
        summary = json.loads((folder / "summary.json").read_text())
        row = {"seed": s} | {k: v for k, v in summary.items() if k != "seed"
                             and (v is None or isinstance(v, (str, int, float, bool)))}
        if kind != "homogenize" and (folder / "cracks.csv").is_file():
            row["cracks"] = final_crack_count(folder / "cracks.csv")
        rows.append(row)
    return rows


def final_crack_count(path: Path) -> int:
    """Macro-cracks (clusters of broken facets) at the last recorded point of cracks.csv."""
    events = [int(line.split(",", 1)[0]) for line in path.read_text().splitlines()[1:] if line]
    return events.count(max(events)) if events else 0


NO_STATS = {"mean": None, "sd": None, "min": None, "max": None, "n": 0}


def sweep_stats(rows: list[dict]) -> dict:
    """Per column of sweep.csv: mean, sd (sample standard deviation, ddof = 1; null for n < 2),
    min, max and n (the rows that have a number there; a null is a row without it). A column that
    is not numeric in every row that has it (a text, a flag) has nulls and n = 0."""
    stats = {}
    for key in _columns(rows):
        vals = [r[key] for r in rows if _numeric(r.get(key))]
        if not vals or len(vals) < sum(r.get(key) is not None for r in rows):
            stats[key] = dict(NO_STATS)
            continue
        v = np.asarray(vals, dtype=np.float64)
        stats[key] = {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if len(v) > 1 else None,
                      "min": float(v.min()), "max": float(v.max()), "n": len(v)}
    return stats


def _numeric(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _columns(rows: list[dict]) -> list[str]:
    cols: dict[str, None] = {}
    for r in rows:
        cols.update(dict.fromkeys(r))
    return list(cols)


def sweep_csv(rows: list[dict]) -> str:
    """CSV text: a header (the union of the rows' keys, first-seen order) and one line a row."""
    buf = _stdio.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = _columns(rows) or ["seed"]
    w.writerow(cols)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in cols])
    return buf.getvalue()


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)


def write_sweep(out: Path, rows: list[dict], kind: str) -> None:
    """sweep.csv, sweep.json and sweep.png (atomic writes)."""
    io.atomic_write(out / "sweep.csv", sweep_csv(rows))
    io.atomic_write(out / "sweep.json", json.dumps(sweep_stats(rows), indent=2,
                                                   allow_nan=False) + "\n")
    io.atomic_write(out / "sweep.png", sweep_png(rows, kind))


def stats_lines(stats: dict, kind: str) -> list[str]:
    """The statistics a sweep prints, in engineering units (PRINT_UNITS), 4 significant digits:
    ``peak_force: mean 31.38 kN, sd 0.8123 kN, 30.2 to 32.5 kN (n = 6)``."""
    lines = []
    for field in PRINT_FIELDS.get(kind, ()):
        st = stats.get(field)
        if st is None or not st["n"]:
            continue
        scale, unit = PRINT_UNITS.get(field, (1.0, ""))
        u = f" {unit}" if unit else ""
        sd = "" if st["sd"] is None else f", sd {st['sd'] * scale:.4g}{u}"
        lines.append(f"{field}: mean {st['mean'] * scale:.4g}{u}{sd}, {st['min'] * scale:.4g} to "
                     f"{st['max'] * scale:.4g}{u} (n = {st['n']})")
    return lines


def plot_fields(rows: list[dict], kind: str) -> list[str]:
    """The fields drawn in sweep.png for a scene kind, those the rows have."""
    cols = set(_columns(rows))
    return [f for f in PLOT_FIELDS.get(kind, ()) if f in cols]


def sweep_png(rows: list[dict], kind: str) -> bytes:
    """PNG bytes: per plotted field a histogram over the seeds, each seed a tick, the mean."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fields = plot_fields(rows, kind) or ["events"]
    stats = sweep_stats(rows)
    fig = Figure(figsize=(3.2 * len(fields), 2.8), layout="constrained")
    FigureCanvasAgg(fig)
    for ax, field in zip(np.atleast_1d(fig.subplots(1, len(fields))), fields):
        st = stats.get(field)
        _histogram(ax, [r[field] for r in rows if _numeric(r.get(field))], field, st if st and st["n"] else None)
    buf = _stdio.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def _histogram(ax, values: list[float], field: str, st: dict | None) -> None:
    if values:
        ax.hist(values, bins=min(max(len(values), 3), 20), color="0.8", edgecolor="0.4")
        ax.plot(values, np.zeros(len(values)), "|", color="C3", markersize=16, zorder=3,
                clip_on=False)
        ax.axvline(st["mean"], color="C0")
    sd = "" if not st or st["sd"] is None else f" ± {st['sd']:.3g}"
    ax.set_title(f"{field}: {st['mean']:.5g}{sd} (n={st['n']})" if st else field, fontsize=9)
    unit = UNITS.get(field) or UNITS.get(field.split("_")[0], "")
    ax.set_xlabel(f"{field} ({unit})" if unit else field)
    ax.set_ylabel("seeds")
