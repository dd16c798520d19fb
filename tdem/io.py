"""Files: atomic JSON/CSV/NPZ writes, checkpoints (no pickle), meshio VTU + PVD time series."""
from __future__ import annotations

import json
import os
import tempfile
import warnings
import zipfile
from pathlib import Path

import numpy as np

from .errors import NumericalError, TdemError
from .model import BeamState

CURVE_HEADER = "event,load_factor,displacement,force,beam"


def atomic_write(path: Path, data: bytes | str) -> None:
    """Write a file through a temporary file in the same folder, then rename it."""
    def fill(fd: int, tmp: str) -> None:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())
    _through_temporary(Path(path), fill)


def _through_temporary(path: Path, fill) -> None:
    """``fill(fd, tmp)`` writes (and syncs) a temporary file beside ``path`` (its descriptor
    open, which fill closes), then the file replaces ``path``; on any failure the temporary
    file goes and an OSError names ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _temporary(path)
    try:
        fill(fd, tmp)
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        _name_the_file(exc, path)
        raise


def _temporary(path: Path) -> tuple[int, str]:
    """A temporary file beside ``path``, ``.<name>.<8 random characters>`` (what tdem.outdir
    recognises as tdem's and removes after a kill), with the umask's permissions."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name + ".")
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)                  # mkstemp creates 0600
    return fd, tmp


def _name_the_file(exc: BaseException, path: Path) -> None:
    """An OSError of a write (a full disk: write() names no file) names the file it was for."""
    if isinstance(exc, OSError) and exc.filename is None:
        exc.filename = str(path)


def file_head(path: Path, size: int) -> bytes:
    """The first ``size`` bytes of a file, b"" where it cannot be read (tdem's own files are
    told from others by them)."""
    try:
        with open(path, "rb") as f:
            return f.read(size)
    except OSError:
        return b""


def write_json(path: Path, obj: dict) -> None:
    """Write ``obj`` as JSON; a NaN or an infinity in it is a NumericalError (nothing written)."""
    try:
        text = json.dumps(obj, indent=2, sort_keys=False, allow_nan=False)
    except ValueError:
        bad = [k for k, v in obj.items() if isinstance(v, float) and not np.isfinite(v)]
        raise NumericalError(f"{path}: non-finite result {', '.join(bad) or '(nested)'}: "
                             "nothing written") from None
    atomic_write(path, text + "\n")


ZIP_DATE = (1980, 1, 1, 0, 0, 0)     # fixed member dates: the same arrays give the same bytes


def npz_bytes(**arrays) -> bytes:
    """The bytes of an uncompressed .npz (what np.savez writes) without the time stamps."""
    import io as _io
    buf = _io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        for name, value in arrays.items():
            with zf.open(zipfile.ZipInfo(name + ".npy", date_time=ZIP_DATE), "w",
                         force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asarray(value), allow_pickle=False)
    return buf.getvalue()


def write_npz(path: Path, **arrays) -> None:
    atomic_write(path, npz_bytes(**arrays))


def read_npz(path: Path) -> dict:
    """Arrays of an .npz run file; a missing, truncated or otherwise damaged file (or one that
    holds pickled objects) is a TdemError naming it."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise TdemError(str(path), "", f"damaged run file ({type(exc).__name__}: {exc})",
                        has_value=False) from None


def curve_text(rows: np.ndarray) -> str:
    """CSV text of the curve: rows (K, 5) = event, load_factor, displacement, force, beam."""
    lines = [CURVE_HEADER]
    lines += [f"{int(r[0])},{r[1]!r},{r[2]!r},{r[3]!r},{int(r[4])}" for r in rows.tolist()]
    return "\n".join(lines) + "\n"


def read_curve(path: Path) -> np.ndarray:
    """curve.csv -> (K, 5) float array (K = 0 for a header-only file); a ValueError for a file
    that is not a curve tdem wrote (another header, another width, a value not finite)."""
    with open(path, encoding="utf-8", errors="replace") as f:
        header = f.readline().rstrip("\r\n")
    if header != CURVE_HEADER:
        raise ValueError(f"curve.csv: its header is not {CURVE_HEADER!r}")
    with warnings.catch_warnings():         # a run without events (homogenize): header only
        warnings.filterwarnings("ignore", "loadtxt: input contained no data", UserWarning)
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size and (data.shape[1] != 5 or not np.isfinite(data).all()):
        raise ValueError("curve.csv: rows of 5 finite values expected")
    return data.reshape(-1, 5)


def write_vtu_particles(path: Path, lat, u: np.ndarray, beam_state: np.ndarray,
                        beam_p: np.ndarray, extra: dict | None = None,
                        beam_fields: dict | None = None) -> None:
    """Nuclei (vertex cells, displacement and rotation) and beams (line cells: kind, broken, P).
    ``extra``: more vector fields per particle (name: (N, nd), the first d components written
    as point data); ``beam_fields``: more cell data per beam (name: (B,)), 0 on the vertex
    cells (docs/outputs.md lists the fields a run writes)."""
    import meshio
    d = lat.dim
    pts = np.zeros((lat.particle_count, 3))
    pts[:, :d] = lat.points
    disp = np.zeros((lat.particle_count, 3))
    disp[:, :d] = u[:, :d]
    rot = np.zeros((lat.particle_count, 3))
    if d == 2:
        rot[:, 2] = u[:, 2]
    else:
        rot[:] = u[:, 3:6]
    n = lat.particle_count
    cells = [("vertex", np.arange(n).reshape(-1, 1)), ("line", lat.beam_nodes)]
    zeros_n = np.zeros(n)
    cell_data = {
        "kind": [zeros_n.astype(np.int32), lat.beam_kind.astype(np.int32)],
        "broken": [zeros_n.astype(np.int32), (beam_state == BeamState.BROKEN).astype(np.int32)],
        "P": [zeros_n, np.asarray(beam_p, dtype=np.float64)],
    }
    for name, field in (beam_fields or {}).items():
        cell_data[name] = [zeros_n, np.asarray(field, dtype=np.float64)]
    point_data = {"displacement": disp, "rotation": rot}
    for name, field in (extra or {}).items():
        point_data[name] = np.zeros((n, 3))
        point_data[name][:, :d] = field[:, :d]
    mesh = meshio.Mesh(pts, cells, point_data=point_data, cell_data=cell_data)
    _write_mesh(path, mesh)


def write_vtu_cracks(path: Path, lat, beams: np.ndarray, opening: np.ndarray,
                     crack_id: np.ndarray) -> None:
    """Broken facets as polygons (3D) or segments (2D), with opening (m) and crack id."""
    import meshio
    d = lat.dim
    verts = np.zeros((len(lat.vertices), 3))
    verts[:, :d] = lat.vertices
    ptr, flat = lat.facet_ptr, lat.facet_vertices
    counts = ptr[beams + 1] - ptr[beams]
    blocks, data_open, data_id = [], [], []
    for m in np.unique(counts):
        sel = np.flatnonzero(counts == m)
        conn = np.stack([flat[ptr[beams[sel]] + k] for k in range(m)], axis=1)
        kind = "line" if d == 2 else ("triangle" if m == 3 else ("quad" if m == 4 else "polygon"))
        blocks.append((kind, conn))
        data_open.append(opening[sel])
        data_id.append(crack_id[sel].astype(np.int32))
    if not blocks:
        blocks, data_open, data_id = [("vertex", np.zeros((0, 1), dtype=np.int64))], [np.zeros(0)], \
            [np.zeros(0, dtype=np.int32)]
    mesh = meshio.Mesh(verts, blocks, cell_data={"opening": data_open, "crack": data_id})
    _write_mesh(path, mesh)


def _write_mesh(path: Path, mesh) -> None:
    """A VTU file written as atomic_write writes: a temporary file beside it (removed on any
    failure, and recognised as tdem's after a kill), synced, then renamed."""
    def fill(fd: int, tmp: str) -> None:
        os.close(fd)                            # meshio writes the file by its name
        mesh.write(tmp, file_format="vtu")
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    _through_temporary(Path(path), fill)


def write_pvd(path: Path, entries: list[tuple[float, int, str]]) -> None:
    """ParaView collection: (time, part, file name relative to the pvd)."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    lines += [f'    <DataSet timestep="{t:.0f}" group="" part="{p}" file="{f}"/>'
              for t, p, f in entries]
    lines += ["  </Collection>", "</VTKFile>"]
    atomic_write(path, "\n".join(lines) + "\n")


def save_lattice(path: Path, lat, bars: list[np.ndarray], lo: np.ndarray, hi: np.ndarray) -> None:
    """The lattice arrays (and bar polylines, domain bounds) a finished run needs to be read."""
    from dataclasses import fields
    arrays = {f.name: getattr(lat, f.name) for f in fields(lat)}
    arrays.update(domain_lo=lo, domain_hi=hi, bar_count=len(bars))
    for k, b in enumerate(bars):
        arrays[f"bar_{k}"] = b
    write_npz(path, **arrays)


def load_lattice(out_dir: Path):
    """Lattice of a run folder (written by save_lattice)."""
    from dataclasses import fields
    from .lattice import Lattice
    data = read_npz(Path(out_dir) / "lattice.npz")
    kw = {f.name: data[f.name] for f in fields(Lattice)}
    kw["dim"], kw["thickness"] = int(kw["dim"]), float(kw["thickness"])
    return Lattice(**kw)


def load_domain(out_dir: Path):
    """(lo, hi, bars) of a run folder."""
    data = read_npz(Path(out_dir) / "lattice.npz")
    return data["domain_lo"], data["domain_hi"], [data[f"bar_{k}"] for k in range(int(data["bar_count"]))]


def scene_toml(data: dict) -> str:
    """A scene as a dict (tomllib's reading of a scene file) back to TOML text: top-level keys,
    tables, arrays of tables and inline tables of strings, numbers, booleans and lists."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        raise TypeError(v)

    lines = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, (dict, list)) or
             (isinstance(v, list) and not (v and isinstance(v[0], dict)))]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines += [f"{kk} = {value(x)}" for kk, x in v.items()]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines.append(f"\n[[{k}]]")
                lines += [f"{kk} = {value(x)}" for kk, x in item.items()]
    return "\n".join(lines) + "\n"
