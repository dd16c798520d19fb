"""Bond-slip of bars (``[[rebar]] bond = "slip"``) and embedded bars: steel nodes joined to the
concrete particles by zero-length bond links that carry Model Code 2010's tau(s) along the bar (docs/model.md,
"Bond slip").

With ``bond = "rigid"`` (the paper's, the default) a bar's steel beams join the concrete particles
whose nuclei sit on the bar. With ``bond = "slip"`` every particle of the bar's chain gets a steel
node at the same place; the bar's steel beams join the steel nodes, and a bond link joins each
steel node to its particle: a spring of zero length, stiff across the bar (translations normal
to it, rotations) and, along its tangent t, the secant of the bond law times the link's contact
area pi phi l (l: the length of bar it carries, half-way to its neighbours). The law is carried
as the engine carries yielding steel (tdem.laws.bond): at stage k a link has the secant through
(s_k, tau(s_k)), and when its slip |(u_steel - u_concrete) . t| reaches s_k it takes the next
one, a rank-1 downdate of K along t, at the exact load factor s_k / |slip per unit load factor|.

The link is a beam of the lattice (length l, normal t) with no section in the kernels: its
element matrix B^T D B (``BondLinks.element_matrices``) and its forces are the host's. With
``link = "embedded"`` (tdem.lattice.add_embedded_bars) the node sits on the bar where it
crosses the particle's cell, and the link acts on the particle's rigid arm r = x_node -
x_particle; beside a bar particle r = 0.

Plain numpy: the per-link arrays (``BondLinks``), the law and its discretisation (``BondLaw``),
the link matrices and forces; the lattice surgery is tdem.lattice.add_steel_nodes and
add_embedded_bars.
"""
from __future__ import annotations

from dataclasses import dataclass, field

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
    repeated after it). A link's axial stiffness at stage k is ``area * secants[law, k]`` (N/m),
    its beam's EA that times its length.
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

    arm: np.ndarray | None = field(default=None, repr=False)    # (L, d) x_node - x_particle (None: 0)
    stage: np.ndarray | None = field(default=None, repr=False)  # (L,) each link's stage (None: 0)

    @property
    def count(self) -> int:
        return len(self.beams)

    def at(self, stage: np.ndarray) -> "BondLinks":
        """These links with their axial secants at ``stage`` (element_matrices, forces)."""
        from dataclasses import replace
        return replace(self, stage=np.asarray(stage))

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
        """(L,) the axial stiffness of each link at its own stage (N/m)."""
        return self.axial(np.zeros(self.count, dtype=np.int64) if self.stage is None else self.stage)

    def kinematics(self, dim: int) -> np.ndarray:
        """(L, nd, 2 nd) B: the link's relative motion (translations, then rotations) from its
        end dofs (particle, steel node). The translation is the node's less that of the
        particle's point on the bar, u_p + theta_p x r with the rigid arm r = x_node -
        x_particle: B u_e = (u_n - u_p - theta_p x r, theta_n - theta_p), zero for every rigid
        motion of the two."""
        nd = 3 if dim == 2 else 6
        nr = nd - dim
        b = np.zeros((self.count, nd, 2 * nd))
        eye_t, eye_r = np.eye(dim), np.eye(nr)
        b[:, :dim, :dim], b[:, :dim, nd:nd + dim] = -eye_t, eye_t
        b[:, dim:, dim:nd], b[:, dim:, nd + dim:] = -eye_r, eye_r
        if self.arm is not None:
            r = self.arm
            if dim == 2:                        # theta x r = theta (-r_y, r_x)
                b[:, 0, 2], b[:, 1, 2] = r[:, 1], -r[:, 0]
            else:                               # theta x r = -[r]x theta
                b[:, 0, 4], b[:, 0, 5] = -r[:, 2], r[:, 1]
                b[:, 1, 3], b[:, 1, 5] = r[:, 2], -r[:, 0]
                b[:, 2, 3], b[:, 2, 4] = -r[:, 1], r[:, 0]
        return b

    def springs(self, dim: int) -> np.ndarray:
        """(L, nd, nd) D: k_a t t^T + k_n (I - t t^T) on the relative translation (k_a the axial
        secant at the links' stage), k_r I on the relative rotation."""
        nd = 3 if dim == 2 else 6
        t = self.tangent
        tt = t[:, :, None] * t[:, None, :]
        d = np.zeros((self.count, nd, nd))
        d[:, :dim, :dim] = self.current()[:, None, None] * tt + \
            self.k_normal[:, None, None] * (np.eye(dim)[None] - tt)
        r = np.arange(dim, nd)
        d[:, r, r] = self.k_rot[:, None]
        return d

    def element_matrices(self, dim: int) -> np.ndarray:
        """(L, 2 nd, 2 nd): each link's B^T D B (kinematics, springs): a spring of zero length
        at the bar, on the particle's rigid arm (no rigid motion strains it)."""
        b = self.kinematics(dim)
        return np.einsum("lji,ljk,lkm->lim", b, self.springs(dim), b)

    def along(self, dim: int) -> np.ndarray:
        """(L, 2 nd) B^T (t, 0): the slip's gradient on the link's end dofs (a step's downdate
        vector)."""
        t = np.zeros((self.count, 3 if dim == 2 else 6))
        t[:, :dim] = self.tangent
        return np.einsum("lji,lj->li", self.kinematics(dim), t)

    def slip_and_forces(self, u: np.ndarray, nodes: np.ndarray,
                        b: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """((L,) the slip t . (u_n - u_p - theta_p x r), (L, 2 nd) K_e u_e: the forces and moments
        of each link on its particle and steel node) for displacements u (N, nd); ``nodes``
        (L, 2) the links' particle and node; ``b`` their kinematics, when the caller has it."""
        dim = self.tangent.shape[1]
        b = self.kinematics(dim) if b is None else b
        ue = u[nodes].reshape(len(nodes), -1)
        rel = np.einsum("lij,lj->li", b, ue)
        return (np.einsum("li,li->l", rel[:, :dim], self.tangent),
                np.einsum("lji,ljk,lk->li", b, self.springs(dim), rel))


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
    """The BondLinks of a lattice's bond beams (None when it has none): per linked bar (slipping,
    or embedded with rigid bond) its law, contact areas pi phi l, k_n = E_s pi l (a steel layer
    one diameter thick over the contact area, per unit of its thickness: stiff against the
    concrete links), k_r = k_n phi^2, the rigid arm r = x_node - x_particle (0 for the steel
    nodes beside bar particles). A rigid embedded bar's links are as stiff along the bar as
    across it (one stage, k_a = k_n)."""
    from .lattice import KIND_BOND, linked_bars
    beams = np.flatnonzero(lat.beam_kind == KIND_BOND)
    if not len(beams):
        return None
    which = linked_bars(bars)
    tables = []
    for b in which:
        bar = bars[b]
        if bar.bond == "slip":
            law = bar_law(bar)
            tables.append((law.breakpoints(), law.secants()))
        else:                                   # k_a = pi phi l secant = k_n = E_s pi l
            tables.append((np.array([np.inf]), np.array([bar.E / bar.diameter])))
    width = max(len(s) for s, _ in tables)
    slips = np.full((len(which), width), np.inf)
    secants = np.zeros((len(which), width))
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
    ends = lat.beam_nodes[beams]
    arm = lat.points[ends[:, 1]] - lat.points[ends[:, 0]]
    return BondLinks(beams, row[bar], lat.beam_normal[beams], length, np.pi * phi * length, k_n,
                     k_n * phi ** 2, slips, secants, arm=arm)
