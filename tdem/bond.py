"""Bond-slip of bars (``[[rebar]] bond = "slip"``): steel nodes beside the bar particles, joined to
them by zero-length bond links that carry Model Code 2010's tau(s) along the bar (docs/model.md,
"Bond slip").

With ``bond = "rigid"`` (the paper's, the default) a bar's steel beams join the concrete particles
whose nuclei sit on the bar. With ``bond = "slip"`` every particle of the bar's chain gets a steel
node at the same place; the bar's steel beams join the steel nodes, and a bond link joins each
steel node to its particle: a spring of zero length, stiff across the bar (translations normal
to it, rotations) and, along its tangent t, the secant of the bond law times the link's contact
area pi phi l (l: the length of bar it carries, half-way to its neighbours). The law is carried
as the engine carries yielding steel: at stage k a link has the secant through (s_k, tau(s_k)),
and when its slip |(u_steel - u_concrete) . t| reaches s_k it takes the next one, a rank-1
downdate of K along t, at the exact load factor s_k / |slip per unit load factor|.

Plain numpy: the per-link arrays (``BondLinks``), the law and its discretisation (``BondLaw``),
the link matrices and forces; the lattice surgery is tdem.lattice.add_steel_nodes.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .references import mc2010_bond_stress
from .scene import BOND_TOL

RESIDUAL_REACH = 10.0    # breakpoints of the residual branch go on to this many times s3


@dataclass(frozen=True)
class BondLaw:
    """MC2010's tau(s) (Pa, m) and its secant discretisation (docs/model.md, "Bond slip")."""

    tau_max: float
    s1: float
    s2: float
    s3: float
    alpha: float
    tau_f: float
    s0: float                 # the first secant's slip (m): the link's initial stiffness tau(s0)/s0
    tol: float = BOND_TOL     # largest relative stress error of a secant on the range it covers

    def tau(self, s):
        return mc2010_bond_stress(s, self.tau_max, self.s1, self.s2, self.s3, self.alpha, self.tau_f)

    def breakpoints(self) -> np.ndarray:
        """The slips s_0 < s_1 < ... at which a link takes its next secant (the secant of stage k
        passes through (s_k, tau(s_k))). Geometric on each branch: on the rise [s0, s1] with the
        ratio q = (1 - tol)^(-1 / (1 - alpha)) at most (a secant through s_k stays within tol of
        tau over [s_(k-1), s_k]), on the plateau, the fall to s3 and the residual branch (to
        RESIDUAL_REACH s3) with 1 / (1 - tol); each branch's count rounded up, so its ends are
        breakpoints. With tau_f = 0 the last breakpoint is the last one below s3."""
        pts = [np.array([self.s0])]

        def branch(a: float, b: float, ratio: float) -> None:
            if b > a:
                n = int(np.ceil(np.log(b / a) / np.log(ratio) - 1e-9))
                pts.append(a * (b / a) ** (np.arange(1, n + 1) / n))

        rise = (1.0 - self.tol) ** (-1.0 / (1.0 - self.alpha)) if self.alpha < 1 else 1.0 / (1.0 - self.tol)
        flat = 1.0 / (1.0 - self.tol)
        branch(self.s0, self.s1, rise)
        branch(self.s1, self.s2, flat)
        branch(self.s2, self.s3, flat)
        if self.tau_f > 0:
            branch(self.s3, RESIDUAL_REACH * self.s3, flat)
        s = np.concatenate(pts)
        return s[self.tau(s) > 0]

    def secants(self) -> np.ndarray:
        """tau(s_k) / s_k (Pa/m) of every stage."""
        s = self.breakpoints()
        return self.tau(s) / s


@dataclass(frozen=True)
class BondLinks:
    """The bond links of a model: L links, R laws (one per slipping bar).

    ``slips[r, k]``: the slip at which a link of law r at stage k takes the next secant (inf at
    its last stage and beyond); ``secants[r, k]``: tau(s_k) / s_k of stage k (the last one
    repeated after it). A link's axial stiffness at stage k is ``area * secants[law, k]`` (N/m).
    """

    beams: np.ndarray         # (L,) beam index of each link (particle i, steel node j)
    law: np.ndarray           # (L,) row of its law in slips / secants
    tangent: np.ndarray       # (L, d) the bar's unit tangent at the link
    length: np.ndarray        # (L,) the length of bar it carries (m), its beam's length
    area: np.ndarray          # (L,) contact area pi phi length (m^2)
    k_normal: np.ndarray      # (L,) N/m, across the bar
    k_rot: np.ndarray         # (L,) N m / rad, the rotations
    slips: np.ndarray = field(repr=False)     # (R, K)
    secants: np.ndarray = field(repr=False)   # (R, K)
    k_axial: np.ndarray | None = field(default=None, repr=False)   # (L,) current; None: stage 0

    @property
    def count(self) -> int:
        return len(self.beams)

    def axial(self, stage: np.ndarray) -> np.ndarray:
        """(L,) the axial stiffness of each link at its ``stage`` (N/m)."""
        k = np.minimum(stage, self.secants.shape[1] - 1)
        return self.area * self.secants[self.law, k]

    def axial_of(self, link: int, stage: int) -> float:
        """The axial stiffness of one link at ``stage`` (N/m)."""
        return float(self.area[link] * self.secants[self.law[link], min(stage, self.secants.shape[1] - 1)])

    def target(self, stage: np.ndarray) -> np.ndarray:
        """(L,) the slip at which each link at ``stage`` takes its next secant (inf: none)."""
        k = np.minimum(stage, self.slips.shape[1] - 1)
        return self.slips[self.law, k]

    def current(self) -> np.ndarray:
        return self.k_axial if self.k_axial is not None else self.axial(np.zeros(self.count, dtype=np.int64))

    def with_axial(self, k_axial: np.ndarray) -> "BondLinks":
        return replace(self, k_axial=k_axial)

    def element_matrices(self, dim: int) -> np.ndarray:
        """(L, 2 nd, 2 nd): [[S, -S], [-S, S]] with S = k_a t t^T + k_n (I - t t^T) on the
        translations and k_r I on the rotations (a spring of zero length: no rigid motion
        strains it)."""
        nd = 3 if dim == 2 else 6
        t = self.tangent
        tt = t[:, :, None] * t[:, None, :]
        s = np.zeros((self.count, nd, nd))
        ka = self.current()[:, None, None]
        s[:, :dim, :dim] = ka * tt + self.k_normal[:, None, None] * (np.eye(dim)[None] - tt)
        r = np.arange(dim, nd)
        s[:, r, r] = self.k_rot[:, None]
        return np.block([[s, -s], [-s, s]])

    def forces(self, u: np.ndarray, nodes: np.ndarray, k_axial: np.ndarray | None = None):
        """(L, nd) the force and moment each link applies to its steel node (its particle gets
        the opposite), for displacements u (N, nd); ``nodes`` (L, 2) its particle and node."""
        dim = self.tangent.shape[1]
        ka = self.current() if k_axial is None else k_axial
        d = u[nodes[:, 1]] - u[nodes[:, 0]]
        along = np.einsum("ij,ij->i", d[:, :dim], self.tangent)
        out = np.empty_like(d)
        out[:, :dim] = -(ka * along)[:, None] * self.tangent \
            - self.k_normal[:, None] * (d[:, :dim] - along[:, None] * self.tangent)
        out[:, dim:] = -self.k_rot[:, None] * d[:, dim:]
        return out


def bar_law(bar) -> BondLaw:
    """The bond law of a [[rebar]] with bond = "slip" (its parsed parameters)."""
    return BondLaw(**dict(bar.bond_law))


def steel_hosts(lat) -> np.ndarray:
    """(N,) the particle each particle stands for: itself, or for a steel node the bar particle
    it is linked to."""
    from .lattice import KIND_BOND
    host = np.arange(lat.particle_count)
    bond = lat.beam_kind == KIND_BOND
    host[lat.beam_nodes[bond, 1]] = lat.beam_nodes[bond, 0]
    return host


def steel_nodes(lat) -> np.ndarray:
    """(N,) bool: the steel nodes (no cell of their own)."""
    from .lattice import KIND_BOND
    out = np.zeros(lat.particle_count, dtype=bool)
    out[lat.beam_nodes[lat.beam_kind == KIND_BOND, 1]] = True
    return out


def build_bond_links(lat, bars) -> BondLinks | None:
    """The BondLinks of a lattice's bond beams (None when it has none): per slipping bar its law,
    contact areas pi phi l, k_n = E_s pi l (a steel layer one diameter thick over the contact
    area, per unit of its thickness: stiff against the concrete links), k_r = k_n phi^2."""
    from .lattice import KIND_BOND
    beams = np.flatnonzero(lat.beam_kind == KIND_BOND)
    if not len(beams):
        return None
    from .lattice import slip_bars
    which = slip_bars(bars)
    laws = [bar_law(bars[b]) for b in which]
    tables = [(law.breakpoints(), law.secants()) for law in laws]
    width = max(len(s) for s, _ in tables)
    slips = np.full((len(laws), width), np.inf)
    secants = np.zeros((len(laws), width))
    for r, (s, k) in enumerate(tables):
        slips[r, : len(s) - 1] = s[:-1]           # the last stage takes no further step
        secants[r, : len(k)] = k
        secants[r, len(k):] = k[-1]
    row = np.full(len(bars), -1)
    row[which] = np.arange(len(which))
    bar = lat.beam_bar[beams]
    phi = np.array([bars[b].diameter for b in bar])
    e_s = np.array([bars[b].E for b in bar])
    length = lat.beam_length[beams]
    k_n = e_s * np.pi * length
    return BondLinks(beams, row[bar], lat.beam_normal[beams], length, np.pi * phi * length, k_n,
                     k_n * phi ** 2, slips, secants)
