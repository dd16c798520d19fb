"""Taichi kernels: loops over beams or particles lifting the element physics of beams.py.

Kernels are built once per dimension (cached factories), take numpy arrays as ndarrays and hold
no state. Thin wrappers below them check shapes and dtypes and allocate outputs.
"""

import ctypes
import functools
import time
from typing import NamedTuple

import numpy as np
import taichi as ti
from taichi.lang import impl

from .beams import critical_factor, end_forces_2d, end_forces_3d

f64_1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
f64_2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
f64_3 = ti.types.ndarray(dtype=ti.f64, ndim=3)
i32_1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
i32_2 = ti.types.ndarray(dtype=ti.i32, ndim=2)
ARGMIN_CHUNKS = 256
RES_TAIL = 3           # the event kernel's res ends with [tie tolerance | lambda_min | its beam]


class Evaluation(NamedTuple):
    """What one event-kernel launch computes for a unit solution u1."""

    forces: np.ndarray        # (N, nd) f = K u1 over the intact beams
    eps: np.ndarray           # (B,) axial strain of every beam
    dth: np.ndarray           # (B,) rotation jump |theta_j - theta_i|
    lam: np.ndarray           # (B,) critical load factor (inf unless intact)
    minimum: tuple            # (lambda_min, its beam) or (inf, -1)


# Columns of the packed per-beam array ``props`` (B, dim + 6): the axis n, then these.
P_LENGTH, P_EA, P_EI, P_GJ, P_INV_EPS, P_INV_THETA = range(6)


def _ends(dim):
    """A function giving the end forces of beam e for a displacement field u (N, 3 or 6), with
    beam e's axis and section in row e of props (see P_LENGTH)."""
    nd = 3 if dim == 2 else 6

    @ti.func
    def ends(e: ti.i32, i: ti.i32, j: ti.i32, u: ti.template(), props: ti.template()):
        fi = ti.Vector([0.0] * nd, dt=ti.f64)
        fj = ti.Vector([0.0] * nd, dt=ti.f64)
        length, ea = props[e, dim + P_LENGTH], props[e, dim + P_EA]
        ei = props[e, dim + P_EI]
        if ti.static(dim == 2):
            n = ti.Vector([props[e, 0], props[e, 1]])
            a, ma, b, mb = end_forces_2d(n, length, ea, ei,
                                         ti.Vector([u[i, 0], u[i, 1]]), u[i, 2],
                                         ti.Vector([u[j, 0], u[j, 1]]), u[j, 2])
            fi = ti.Vector([a[0], a[1], ma])
            fj = ti.Vector([b[0], b[1], mb])
        else:
            n = ti.Vector([props[e, 0], props[e, 1], props[e, 2]])
            a, ma, b, mb = end_forces_3d(
                n, length, ea, ei, props[e, dim + P_GJ],
                ti.Vector([u[i, 0], u[i, 1], u[i, 2]]), ti.Vector([u[i, 3], u[i, 4], u[i, 5]]),
                ti.Vector([u[j, 0], u[j, 1], u[j, 2]]), ti.Vector([u[j, 3], u[j, 4], u[j, 5]]))
            fi = ti.Vector([a[0], a[1], a[2], ma[0], ma[1], ma[2]])
            fj = ti.Vector([b[0], b[1], b[2], mb[0], mb[1], mb[2]])
        return fi, fj

    return ends


@functools.cache
def event_kernel(dim: int, serial: bool = False, inverse_p: bool = False):
    """Kernel: per beam eps1, dtheta1 and critical load factor (inf when not intact), and per
    chunk of beams the smallest factor, then the smallest factor and the smallest beam index
    within the tie tolerance of it (the first chunk whose minimum is within it holds that beam:
    ``_finish_min``'s rule, in a last serial pass over the chunk minima and that chunk); per
    particle the internal forces f = K u over the intact beams. One launch.

    Arguments are packed (Taichi's Python side costs about 8 us an argument, more than a small
    lattice's loops): topo = [beam nodes (2B) | particle pointers (N + 1) | incident beams
    (2B)], props (B, dim + 6) the axis and P_* columns, res = [eps (B) | dth (B) | lam (B) |
    chunk minima (C) | the tie tolerance (in) | lambda_min | its beam, -1 if none], the chunk
    length being ceil(B / C) (``_chunking``).

    End forces are computed once per beam into ``ends`` (B, 2, nd), then gathered per particle
    in a fixed order (no atomics, so results are bitwise reproducible). ``serial``: both loops
    run on the calling thread (Taichi's thread pool costs about 70 us a parallel loop on a CPU,
    more than a small lattice's whole loop gains); the results are bitwise the same either way.
    """
    nd = 3 if dim == 2 else 6
    beam_ends = _ends(dim)
    ip = int(inverse_p)

    @ti.func
    def beam_factors(e: ti.i32, i: ti.i32, j: ti.i32, u: ti.template(), props: ti.template(),
                     res: ti.template(), nb: ti.i32) -> ti.f64:
        """eps1 and dtheta1 of beam e into res, and its critical factor (returned)."""
        s = 0.0
        for k in ti.static(range(dim)):
            s += (u[j, k] - u[i, k]) * props[e, k]
        r = 0.0
        if ti.static(dim == 2):
            r = ti.abs(u[j, 2] - u[i, 2])
        else:
            r = ti.sqrt((u[j, 3] - u[i, 3]) ** 2 + (u[j, 4] - u[i, 4]) ** 2 +
                        (u[j, 5] - u[i, 5]) ** 2)
        eps = s / props[e, dim + P_LENGTH]
        res[e] = eps
        res[nb + e] = r
        lam = critical_factor(eps, r, props[e, dim + P_INV_EPS], props[e, dim + P_INV_THETA], ip)
        res[2 * nb + e] = lam
        return lam

    @ti.kernel
    def kernel(u: f64_2, topo: i32_1, props: f64_2, state: i32_1, res: f64_1, ends: f64_3,
               out: f64_2):
        nb, npart = state.shape[0], u.shape[0]
        nc = res.shape[0] - 3 * nb - RES_TAIL
        chunk = ti.max(1, (nb + nc - 1) // nc)
        if ti.static(serial):
            ti.loop_config(serialize=True)
            for p in range(npart):
                for c in ti.static(range(nd)):
                    out[p, c] = 0.0
        ti.loop_config(serialize=serial)
        for c in range(nc):
            m = ti.math.inf
            for e in range(c * chunk, ti.min((c + 1) * chunk, nb)):
                i, j = topo[2 * e], topo[2 * e + 1]
                lam = beam_factors(e, i, j, u, props, res, nb)
                if state[e] == 0:
                    m = ti.min(m, lam)
                    fi, fj = beam_ends(e, i, j, u, props)
                    for k in ti.static(range(nd)):
                        if ti.static(serial):
                            # one pass in beam order: each particle gets its beams' end forces
                            # in increasing beam order, the gather's order below
                            out[i, k] += fi[k]
                            out[j, k] += fj[k]
                        else:
                            ends[e, 0, k] = fi[k]
                            ends[e, 1, k] = fj[k]
                else:
                    res[2 * nb + e] = ti.math.inf
            res[3 * nb + c] = m
        if ti.static(not serial):
            for p in range(npart):
                acc = ti.Vector([0.0] * nd, dt=ti.f64)
                for k in range(topo[2 * nb + p], topo[2 * nb + p + 1]):
                    e = topo[2 * nb + npart + 1 + k]
                    if state[e] == 0:
                        side = 0 if topo[2 * e] == p else 1
                        for c in ti.static(range(nd)):
                            acc[c] += ends[e, side, c]
                for c in ti.static(range(nd)):
                    out[p, c] = acc[c]
        ti.loop_config(serialize=True)
        for _ in range(1):
            m = ti.math.inf
            for c in range(nc):
                m = ti.min(m, res[3 * nb + c])
            idx = -1
            if m < ti.math.inf:
                thr = m * (1.0 + res[3 * nb + nc])
                c = 0
                while res[3 * nb + c] > thr:
                    c += 1
                idx = c * chunk
                while res[2 * nb + idx] > thr:
                    idx += 1
            res[3 * nb + nc + 1] = m
            res[3 * nb + nc + 2] = idx

    return kernel


def _chunking(beams: int) -> tuple[int, int]:
    """(C, chunk): the number of chunk minima of the event kernel and the chunk length."""
    c = max(1, min(ARGMIN_CHUNKS, beams))
    return c, max(1, -(-beams // c))


def _finish_min(lam: np.ndarray, cmin: np.ndarray, chunk: int, rel_tol: float
                ) -> tuple[float, int]:
    """(lambda_min, the smallest beam index within rel_tol of it) from the chunk minima: the
    first chunk whose minimum is within the tolerance holds that index. (inf, -1) if none.
    The numpy form of the event kernel's last pass (its reference in the tests)."""
    m = float(cmin.min()) if len(cmin) else np.inf
    if not np.isfinite(m):
        return np.inf, -1
    thr = m * (1.0 + rel_tol)
    c = int(np.flatnonzero(cmin <= thr)[0])
    return m, c * chunk + int(np.flatnonzero(lam[c * chunk:(c + 1) * chunk] <= thr)[0])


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
    """Kernel: _argmin alone, all in Taichi (the event kernel finds the same minimum from its
    chunk minima in one serial pass, _finish_min's rule)."""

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


_F64 = np.dtype(np.float64)


class BeamKernels:
    """The per-event kernels bound to one model's arrays, packed for the event kernel
    (int32/float64, contiguous; see event_kernel). ``props`` holds the model's sections and
    thresholds (``normal``, ``length``, ``ea``, ``ei``, ``gj``, ``inv_eps`` and ``inv_theta`` are
    views of it); the event loop passes its own copy, the event state's, to ``evaluate``."""

    def __init__(self, model):
        lat = model.lattice
        self.dim = lat.dim
        self.nd = 3 if lat.dim == 2 else 6
        n, b = lat.particle_count, lat.beam_count
        self.props = np.zeros((b, self.dim + 6))
        self.props[:, :self.dim] = lat.beam_normal
        for col, values in ((P_LENGTH, lat.beam_length), (P_EA, model.ea), (P_EI, model.ei),
                            (P_GJ, model.gj), (P_INV_EPS, model.inv_eps_cr),
                            (P_INV_THETA, model.inv_theta_cr)):
            self.props[:, self.dim + col] = values
        ends = np.concatenate([lat.beam_nodes[:, 0], lat.beam_nodes[:, 1]])
        beams = np.concatenate([np.arange(b)] * 2)
        order = np.lexsort((beams, ends))
        ptr = np.concatenate([[0], np.cumsum(np.bincount(ends, minlength=n))])
        self.topo = _i32(np.concatenate([np.ravel(lat.beam_nodes), ptr, beams[order]]))
        self.nodes = self.topo[:2 * b].reshape(b, 2)
        self.ptr = self.topo[2 * b:2 * b + n + 1]
        self.incident = self.topo[2 * b + n + 1:]
        # the particle at the other end of each incidence (connectivity searches, host side)
        owner = np.repeat(np.arange(n), np.diff(self.ptr))
        self.other = lat.beam_nodes[self.incident].sum(axis=1) - owner
        self.ptr_list = self.ptr.tolist()
        self.eps, self.dth, self.lam = np.zeros(b), np.zeros(b), np.zeros(b)
        self._val, self._idx = np.zeros(1), np.zeros(1, dtype=np.int32)
        self._ends = np.zeros((b, 2, self.nd))
        self._nc, self._chunk = _chunking(b)
        self.minimum = (np.inf, -1)
        self._u_shape, self._res_len = (n, self.nd), 3 * b + self._nc + RES_TAIL
        self._checked = (None, None)    # the (state, props) arrays evaluate last found right
        # loop mode of the event kernel: True serial, False parallel, None still timing both
        self.serial = _serial_default(b)
        self._timings: list[tuple[bool, float]] = []

    def _column(k):
        def get(self):
            return self.props[:, self.dim + k]

        def put(self, values):
            self.props[:, self.dim + k] = values
        return property(get, put)

    length, ea, ei, gj = _column(P_LENGTH), _column(P_EA), _column(P_EI), _column(P_GJ)
    inv_eps, inv_theta = _column(P_INV_EPS), _column(P_INV_THETA)
    del _column

    @property
    def normal(self) -> np.ndarray:
        return self.props[:, :self.dim]

    def evaluate(self, u: np.ndarray, state: np.ndarray, inverse_p: bool,
                 rel_tol: float = 1e-12, props: np.ndarray | None = None) -> Evaluation:
        """One launch per event: f = K u (N, nd), per beam eps, dth, lam (B,) and the minimum
        (lambda_min, beam), returned as fresh arrays (also kept as the attributes of the same
        names, the latest call's).

        u: (N, nd) unit solution; state: (B,) int32, 0 for an intact beam; props: the current
        sections and thresholds, (B, dim + 6) like ``self.props`` (the model's, by default).
        """
        props = self.props if props is None else props
        checked = self._checked
        if u.shape != self._u_shape or state is not checked[0] or props is not checked[1]:
            if u.shape != self._u_shape or state.dtype != np.int32 or \
                    state.shape != (len(self.props),) or props.shape != self.props.shape or \
                    props.dtype != np.float64 or not props.flags.c_contiguous:
                raise ValueError(f"u must be (N, {self.nd}), state int32 and props like the "
                                 f"model's, got {u.shape}, {state.dtype}, {props.shape}")
            self._checked = (state, props)      # the same arrays next time: not checked again
        out = np.empty(self._u_shape)
        b = len(state)
        res = np.empty(self._res_len)
        res[-RES_TAIL] = rel_tol
        self.eps, self.dth, self.lam = res[:b], res[b:2 * b], res[2 * b:3 * b]
        serial = self.serial
        if u.dtype is not _F64 or not u.flags.c_contiguous:
            u = _f64(u)
        args = (u, self.topo, props, state, res, self._ends, out)
        if serial is not None:
            launch(event_kernel(self.dim, serial, bool(inverse_p)), args)
        else:                               # still timing both loop modes
            serial = len(self._timings) % 2 == 1
            t = time.perf_counter()
            launch(event_kernel(self.dim, serial, bool(inverse_p)), args)
            self._timed(serial, time.perf_counter() - t)
        val, idx = float(res[-2]), int(res[-1])
        self.minimum = (val, idx) if idx >= 0 else (np.inf, -1)
        return Evaluation(out, self.eps, self.dth, self.lam, self.minimum)

    def _timed(self, serial: bool, seconds: float) -> None:
        """Record a timing launch; after TUNE_LAUNCHES of each mode (the first of each, which
        compiles, left out) keep the mode with the smaller best time."""
        self._timings.append((serial, seconds))
        if len(self._timings) == 2 * (TUNE_LAUNCHES + 1):
            best = {m: min(t for k, t in self._timings[2:] if k == m) for m in (False, True)}
            self.serial = best[True] <= best[False]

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


# --------------------------------------------------------------------------- the launch itself
class _Launcher:
    """A compiled Taichi kernel whose arguments are all contiguous numpy arrays, launched on the
    CPU without Taichi's Python argument handling.

    A call of a Taichi kernel spends about 7 us of Python on each array argument (its shape
    product, np.iinfo, ``ndarray.ctypes``) and some more on the call itself: about 0.09 ms of a
    0.29 ms event-kernel launch at 64 x 64 (docs/performance.md, "The event kernel"). This sets
    the same pointers, byte counts and shapes on a launch context of the same compiled kernel
    that Taichi's own call would (its ``launch_kernel`` for a C-contiguous numpy array), so the
    kernel computes the same bits. Each array must keep the dtype and the number of dimensions
    it had in Taichi's own first call (the compiled instance is for those): anything else, or a
    Taichi runtime started anew since, goes back through Taichi's own call."""

    def __init__(self, kernel, args: tuple):
        prim = kernel._primal
        instance, _ = prim.mapper.lookup(args)
        self.kernel = prim.compiled_kernels[(prim.func, instance, prim.autodiff_mode)]
        self.prog = impl.get_runtime().prog
        self.compiled = self.prog.compile_kernel(self.prog.config(), self.prog.get_device_caps(),
                                                 self.kernel)
        self.types = tuple((a.dtype, a.ndim) for a in args)
        # per argument, the last array seen there and its data address: most of an event's
        # arrays (topology, sections, states) are the same objects launch after launch (an
        # array's data never moves; held here, its address cannot pass to another array)
        self._last: list = [(None, None)] * len(args)

    def fits(self, args: tuple) -> bool:
        if impl.get_runtime().prog is not self.prog or len(args) != len(self.types):
            return False
        last = self._last
        return all((a is last[i][0] and a.ndim == nd) or (
            isinstance(a, np.ndarray) and a.dtype == dt and a.ndim == nd and a.flags.c_contiguous)
                   for i, (a, (dt, nd)) in enumerate(zip(args, self.types)))

    def __call__(self, args: tuple) -> None:
        ctx = self.kernel.make_launch_context()
        last = self._last
        for i, a in enumerate(args):
            held, address = last[i]
            if a is not held:
                address = _address(a)
                last[i] = (a, address)
            ctx.set_arg_external_array_with_shape((i,), address, a.nbytes, a.shape, 0)
        self.prog.launch_kernel(self.compiled, ctx)


def _address(a: np.ndarray) -> int:
    """The address of an array's first byte: through the buffer protocol where the array is
    writeable, C-contiguous and not empty (a third of ``__array_interface__``'s cost), else
    from it."""
    if a.flags.writeable and a.flags.c_contiguous and a.nbytes:
        return ctypes.addressof(ctypes.c_char.from_buffer(a))
    return a.__array_interface__["data"][0]


_LAUNCHERS: dict = {}


def launch(kernel, args: tuple) -> None:
    """kernel(*args) for a kernel of numpy-array arguments only: on the CPU after Taichi's own
    first call, through ``_Launcher`` (the same compiled kernel, the same bits); on a GPU, and
    whenever the launcher does not fit the arguments, through Taichi's own call."""
    fast = _LAUNCHERS.get(kernel)
    if fast is not None and fast.fits(args):
        fast(args)
        return
    kernel(*args)
    if kernel in _LAUNCHERS and fast is None:
        return                                  # a Taichi whose internals the launcher lacks
    if impl.current_cfg().arch == ti.cpu and all(isinstance(a, np.ndarray) for a in args):
        try:
            _LAUNCHERS[kernel] = _Launcher(kernel, args)
        except (AttributeError, KeyError, TypeError):   # not Taichi 1.7's internals
            _LAUNCHERS[kernel] = None


SERIAL_BELOW = 50_000   # beams: below, a CPU runs the event kernel's loops serially
TUNE_LAUNCHES = 3       # from SERIAL_BELOW up, timed launches of each mode before choosing


def _serial_default(beams: int) -> bool | None:
    """The event kernel's loop mode: serial on a CPU below SERIAL_BELOW beams (Taichi's thread
    pool costs about 70 us a parallel loop, more than such a lattice's loop gains from it:
    docs/performance.md, "Event kernel") and on a CPU where Taichi has one thread
    (``TI_CPU_MAX_NUM_THREADS=1``: a parallel loop has nothing to gain, and timing it would
    compile the kernel twice); None (time both on the first launches, keep the faster) on a
    CPU from there up; parallel on a GPU. Both modes give bitwise the same results, so the
    choice never changes an answer."""
    cfg = impl.current_cfg()
    if cfg.arch != ti.cpu:
        return False
    return True if beams < SERIAL_BELOW or cfg.cpu_max_num_threads == 1 else None


def _chunk_arrays(n: int) -> tuple[int, np.ndarray, np.ndarray]:
    """Chunk length and scratch arrays of the two-level argmin over n entries (the event
    kernel's chunks, ``_chunking``; trailing chunks may be empty)."""
    chunks, chunk = _chunking(n)
    return chunk, np.zeros(chunks), np.zeros(chunks, dtype=np.int32)
