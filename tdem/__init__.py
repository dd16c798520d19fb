"""tdem: discrete-element cracking of reinforced concrete (Voronoi beam lattice, elastic prediction).

From Python (docs/engineering.md, "Python"):

    import tdem
    run = tdem.run("scene.toml", out="out/beam")     # or a scene as a dict
    run.summary["peak_force"], run.curve["force"], run.crack_widths["w_face_m"]
    again = tdem.load("out/beam")                     # a finished run folder, read back

Bad input raises tdem.TdemError with the command line's one-line message. Importing tdem loads
neither Taichi nor numpy: ``run`` starts Taichi on first use.
"""
from __future__ import annotations

__version__ = "0.1.0"
__all__ = ["run", "load", "TdemError", "NumericalError"]

from .errors import NumericalError, TdemError


def run(scene, out=None, *, resume: bool = False, overwrite: bool = False,
        max_events: int | None = None, arch: str = "cpu", service_force: float | None = None,
        progress: str | None = "auto", allow_external_files: bool = False):
    """Run a scene as ``tdem run`` does and return its results (tdem.results.RunResult).

    Parameters
    ----------
    scene : a scene file (str or Path), or a scene as a dict (the TOML file's tables; its
        relative paths are taken from the working directory).
    out : the output folder (default ``out/<scene name>``), with the command line's rules
        (``resume``, ``overwrite``; docs/user-guide.md).
    max_events, arch, service_force, allow_external_files : as ``--max-events``, ``--arch``,
        ``--service-force``, ``--allow-external-files``.
    progress : "auto" (a bar on a terminal, else one line on stderr every output.every events;
        nothing with CI set), "bar", "lines" or None.

    Raises
    ------
    TdemError
        Bad input, with the message ``tdem run`` prints after ``error:``. A call that fails
        leaves nothing of its run in ``out`` (unless it resumed one), so it can be made again.
    """
    from pathlib import Path

    from .backend import ensure_taichi
    from .results import load_run
    from .run import default_out, run_scene, unwritable
    from .scene import with_service_force
    import math
    import os
    if resume and overwrite:
        raise TdemError("tdem.run", "overwrite", "give either resume or overwrite", has_value=False)
    if max_events is not None and (isinstance(max_events, bool) or not isinstance(max_events, int)
                                   or max_events < 1):
        raise TdemError("tdem.run", "max_events", "must be a positive integer", max_events)
    if arch not in ("cpu", "gpu"):
        raise TdemError("tdem.run", "arch", 'must be "cpu" or "gpu"', arch)
    if service_force is not None and (isinstance(service_force, bool) or
                                      not isinstance(service_force, (int, float)) or
                                      not math.isfinite(service_force)):
        raise TdemError("tdem.run", "service_force", "must be a number (N)", service_force)
    if out is not None and not isinstance(out, (str, os.PathLike)):
        raise TdemError("tdem.run", "out", "must be a folder's path (str or Path)", out)
    sc = _scene(scene, allow_external_files)
    if service_force is not None:
        sc = with_service_force(sc, float(service_force), "tdem.run", "service_force")
    if out is not None and str(out) == "":
        raise TdemError("tdem.run", "out", "must name a folder", out)
    out = Path(out) if out is not None else default_out(sc)
    from . import outdir
    outdir.check(out, sc.name, "resume" if resume else "overwrite" if overwrite else "new")
    ensure_taichi(arch)
    try:
        run_scene(sc, out, resume=resume, max_events=max_events, arch=arch, overwrite=overwrite,
                  progress=progress, keep_partial=False)
    except OSError as exc:
        raise unwritable(exc, out) from None
    return load_run(out)


_run = run      # tdem.run once the submodule tdem.run is loaded passes calls here (tdem/run.py)


def load(out):
    """A finished run folder read back (tdem.results.RunResult): summary, curve, cracks,
    crack_widths, crack_stages and scene; TdemError for a folder that holds none."""
    from .results import load_run
    return load_run(out)


def _scene(scene, allow_external: bool):
    """A Scene from a path, a dict or a Scene."""
    import copy
    from dataclasses import replace
    from pathlib import Path

    from .scene import Scene, inputs_digest, load_scene, parse_scene
    if isinstance(scene, Scene):
        return scene
    if isinstance(scene, dict):
        data = copy.deepcopy(scene)
        parsed = parse_scene(copy.deepcopy(data), Path("<scene dict>"), allow_external=allow_external)
        return replace(parsed, digest=inputs_digest(data, parsed.input_files))
    if isinstance(scene, (str, Path)):
        return load_scene(scene, allow_external=allow_external)
    raise TdemError("tdem.run", "scene", "must be a scene file's path or a scene dict",
                    type(scene).__name__)
