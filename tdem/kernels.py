"""Taichi kernels: loops over beams or particles lifting the element physics of beams.py.

Kernels are built once per dimension (cached factories), take numpy arrays as ndarrays and hold
no state. Thin wrappers below them check shapes and dtypes and allocate outputs.
"""

import functools
from typing import NamedTuple

import numpy as np
import taichi as ti

from .beams import critical_factor, end_forces_2d, end_forces_3d

f64_1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
f64_2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
f64_3 = ti.types.ndarray(dtype=ti.f64, ndim=3)
i32_1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
i32_2 = ti.types.ndarray(dtype=ti.i32, ndim=2)
ARGMIN_CHUNKS = 256


class Evaluation(NamedTuple):
    """What one event-kernel launch computes for a unit solution u1."""

    forces: np.ndarray        # (N, nd) f = K u1 over the intact beams
    eps: np.ndarray           # (B,) axial strain of every beam
    dth: np.ndarray           # (B,) rotation jump |theta_j - theta_i|
    lam: np.ndarray           # (B,) critical load factor (inf unless intact)
    minimum: tuple            # (lambda_min, its beam) or (inf, -1)


def _ends(dim):
    """A function giving the end forces of beam e for a displacement field u (N, 3 or 6)."""
    nd = 3 if dim == 2 else 6

    @ti.func
    def ends(e: ti.i32, u: ti.template(), nodes: ti.template(), normal: ti.template(),
             length: ti.template(), ea: ti.template(), ei: ti.template(), gj: ti.template()):
        i, j = nodes[e, 0], nodes[e, 1]
        fi = ti.Vector([0.0] * nd, dt=ti.f64)
        fj = ti.Vector([0.0] * nd, dt=ti.f64)
        if ti.static(dim == 2):
            n = ti.Vector([normal[e, 0], normal[e, 1]])
            a, ma, b, mb = end_forces_2d(n, length[e], ea[e], ei[e],
                                         ti.Vector([u[i, 0], u[i, 1]]), u[i, 2],
                                         ti.Vector([u[j, 0], u[j, 1]]), u[j, 2])
            fi = ti.Vector([a[0], a[1], ma])
            fj = ti.Vector([b[0], b[1], mb])
        else:
            n = ti.Vector([normal[e, 0], normal[e, 1], normal[e, 2]])
            a, ma, b, mb = end_forces_3d(
                n, length[e], ea[e], ei[e], gj[e],
                ti.Vector([u[i, 0], u[i, 1], u[i, 2]]), ti.Vector([u[i, 3], u[i, 4], u[i, 5]]),
                ti.Vector([u[j, 0], u[j, 1], u[j, 2]]), ti.Vector([u[j, 3], u[j, 4], u[j, 5]]))
            fi = ti.Vector([a[0], a[1], a[2], ma[0], ma[1], ma[2]])
            fj = ti.Vector([b[0], b[1], b[2], mb[0], mb[1], mb[2]])
        return fi, fj

    return ends


@functools.cache
def event_kernel(dim: int):
    """Kernel: per beam eps1, dtheta1 and critical load factor (inf when not intact), per
    particle the internal forces f = K u over the intact beams, then the smallest factor and
    its beam (_argmin), all in one launch.

    End forces are computed once per beam into ``ends`` (B, 2, nd), then gathered per particle
    in a fixed order (no atomics, so results are bitwise reproducible).
    """
    nd = 3 if dim == 2 else 6
    beam_ends = _ends(dim)

    @ti.kernel
    def kernel(u: f64_2, nodes: i32_2, normal: f64_2, length: f64_1, ea: f64_1, ei: f64_1,
               gj: f64_1, inv_eps: f64_1, inv_theta: f64_1, state: i32_1, inverse_p: ti.i32,
               ptr: i32_1, incident: i32_1, eps: f64_1, dth: f64_1, lam: f64_1, ends: f64_3,
               out: f64_2, rel_tol: ti.f64, chunk: ti.i32, cmin: f64_1, cidx: i32_1,
               out_val: f64_1, out_idx: i32_1):
        for e in range(nodes.shape[0]):
            i, j = nodes[e, 0], nodes[e, 1]
            s = 0.0
            for k in ti.static(range(dim)):
                s += (u[j, k] - u[i, k]) * normal[e, k]
            r = 0.0
            if ti.static(dim == 2):
                r = ti.abs(u[j, 2] - u[i, 2])
            else:
                r = ti.sqrt((u[j, 3] - u[i, 3]) ** 2 + (u[j, 4] - u[i, 4]) ** 2 +
                            (u[j, 5] - u[i, 5]) ** 2)
            eps[e] = s / length[e]
            dth[e] = r
            lam[e] = ti.math.inf
            if state[e] == 0:
                lam[e] = critical_factor(eps[e], r, inv_eps[e], inv_theta[e], inverse_p)
                fi, fj = beam_ends(e, u, nodes, normal, length, ea, ei, gj)
                for k in ti.static(range(nd)):
                    ends[e, 0, k] = fi[k]
                    ends[e, 1, k] = fj[k]
        for p in range(ptr.shape[0] - 1):
            acc = ti.Vector([0.0] * nd, dt=ti.f64)
            for k in range(ptr[p], ptr[p + 1]):
                e = incident[k]
                if state[e] == 0:
                    side = 0 if nodes[e, 0] == p else 1
                    for c in ti.static(range(nd)):
                        acc[c] += ends[e, side, c]
            for c in ti.static(range(nd)):
                out[p, c] = acc[c]
        _argmin(lam, rel_tol, chunk, cmin, cidx, out_val, out_idx)

    return kernel


@ti.func
def _argmin(lam: ti.template(), rel_tol: ti.f64, chunk: ti.i32, cmin: ti.template(),
            cidx: ti.template(), out_val: ti.template(), out_idx: ti.template()):
    """The smallest lambda and the smallest beam index within a relative tie tolerance.

    Chunked two-level reduction (exact, so deterministic): chunk minima, then the global
    minimum, then per chunk the first index within the tolerance, then the smallest.
    """
    for c in range(cmin.shape[0]):
        cmin[c] = _chunk_min(lam, c, chunk)
    for _ in range(1):
        out_val[0] = _min_of(cmin)
    for c in range(cidx.shape[0]):
        cidx[c] = _chunk_first(lam, c, chunk, out_val[0] * (1.0 + rel_tol))
    for _ in range(1):
        out_idx[0] = _min_of(cidx)


@ti.func
def _chunk_min(lam: ti.template(), c: ti.i32, chunk: ti.i32) -> ti.f64:
    m = ti.math.inf
    for e in range(c * chunk, ti.min((c + 1) * chunk, lam.shape[0])):
        m = ti.min(m, lam[e])
    return m


@ti.func
def _chunk_first(lam: ti.template(), c: ti.i32, chunk: ti.i32, thr: ti.f64) -> ti.i32:
    n = lam.shape[0]
    idx = n
    for e in range(c * chunk, ti.min((c + 1) * chunk, n)):
        if lam[e] <= thr and idx == n:
            idx = e
    return idx


@ti.func
def _min_of(a: ti.template()):
    m = a[0]
    for c in range(1, a.shape[0]):
        m = ti.min(m, a[c])
    return m


@functools.cache
def argmin_kernel():
    """Kernel: _argmin alone (the event kernel ends with the same reduction)."""

    @ti.kernel
    def kernel(lam: f64_1, rel_tol: ti.f64, chunk: ti.i32, cmin: f64_1, cidx: i32_1,
               out_val: f64_1, out_idx: i32_1):
        _argmin(lam, rel_tol, chunk, cmin, cidx, out_val, out_idx)

    return kernel


# --------------------------------------------------------------------------- launch wrappers
def _i32(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int32)


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


class BeamKernels:
    """The per-event kernels bound to one model's frozen arrays (int32/float64, contiguous)."""

    def __init__(self, model):
        lat = model.lattice
        self.dim = lat.dim
        self.nd = 3 if lat.dim == 2 else 6
        self.nodes = _i32(lat.beam_nodes)
        self.normal = _f64(lat.beam_normal)
        self.length = _f64(lat.beam_length)
        self.ea, self.ei, self.gj = _f64(model.ea), _f64(model.ei), _f64(model.gj)
        self.inv_eps, self.inv_theta = _f64(model.inv_eps_cr), _f64(model.inv_theta_cr)
        n = lat.particle_count
        ends = np.concatenate([lat.beam_nodes[:, 0], lat.beam_nodes[:, 1]])
        beams = np.concatenate([np.arange(lat.beam_count)] * 2)
        order = np.lexsort((beams, ends))
        self.incident = _i32(beams[order])
        self.ptr = _i32(np.concatenate([[0], np.cumsum(np.bincount(ends, minlength=n))]))
        b = lat.beam_count
        self.eps, self.dth, self.lam = np.zeros(b), np.zeros(b), np.zeros(b)
        self._val, self._idx = np.zeros(1), np.zeros(1, dtype=np.int32)
        self._ends = np.zeros((b, 2, self.nd))
        self._chunks = (*_chunk_arrays(b), self._val, self._idx)
        self.minimum = (np.inf, -1)

    def evaluate(self, u: np.ndarray, state: np.ndarray, inverse_p: bool,
                 rel_tol: float = 1e-12) -> Evaluation:
        """One launch per event: f = K u (N, nd), per beam eps, dth, lam (B,) and the minimum
        (lambda_min, beam), returned as fresh arrays (also kept as the attributes of the same
        names, the latest call's).

        u: (N, nd) unit solution; state: (B,) int32, 0 for an intact beam.
        """
        if u.shape != (len(self.ptr) - 1, self.nd) or state.dtype != np.int32:
            raise ValueError(f"u must be (N, {self.nd}) and state int32, got {u.shape}, {state.dtype}")
        out = np.zeros_like(u)
        b = len(self.length)
        self.eps, self.dth, self.lam = np.zeros(b), np.zeros(b), np.zeros(b)
        event_kernel(self.dim)(_f64(u), self.nodes, self.normal, self.length, self.ea, self.ei,
                               self.gj, self.inv_eps, self.inv_theta, state, int(inverse_p),
                               self.ptr, self.incident, self.eps, self.dth, self.lam, self._ends,
                               out, rel_tol, *self._chunks)
        self.minimum = self._result()
        return Evaluation(out, self.eps, self.dth, self.lam, self.minimum)

    def critical(self, u: np.ndarray, state: np.ndarray, inverse_p: bool) -> np.ndarray:
        """Critical load factors (B,) for the unit solution u (N, nd); also fills eps, dth."""
        return self.evaluate(u, state, inverse_p).lam

    def forces(self, u: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Internal forces f = K u per particle (N, nd) over the intact beams."""
        return self.evaluate(u, state, False).forces

    def argmin(self, lam: np.ndarray, rel_tol: float = 1e-12) -> tuple[float, int]:
        """(lambda_min, smallest beam index within rel_tol of it); (inf, -1) when all are inf."""
        lam = _f64(lam)
        chunk, cmin, cidx = _chunk_arrays(len(lam))
        argmin_kernel()(lam, rel_tol, chunk, cmin, cidx, self._val, self._idx)
        return self._result()

    def _result(self) -> tuple[float, int]:
        val, idx = float(self._val[0]), int(self._idx[0])
        return (val, idx) if np.isfinite(val) else (np.inf, -1)


def _chunk_arrays(n: int) -> tuple[int, np.ndarray, np.ndarray]:
    """Chunk length and scratch arrays of the two-level argmin over n entries."""
    chunk = max(1, -(-n // ARGMIN_CHUNKS))
    chunks = max(1, -(-n // chunk))
    return chunk, np.zeros(chunks), np.zeros(chunks, dtype=np.int32)
