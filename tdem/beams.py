"""Element physics of one Euler-Bernoulli beam, as Taichi functions (float64).

Isotropic sections make the global element matrix a function of the axis n alone: with
N = n n^T, Q = I - N, c = 6 EI / l^2, the end forces of a beam i -> j are, in 3D,

    F_i = -(EA/l)(n.D) n - (12 EI/l^3) Q D - c n x (r_i + r_j),   F_j = -F_i,
    M_i = -c n x D + (GJ/l)(n.(r_i - r_j)) n + (EI/l) Q (4 r_i + 2 r_j),
    M_j = -c n x D + (GJ/l)(n.(r_j - r_i)) n + (EI/l) Q (2 r_i + 4 r_j),

with D = u_j - u_i; in 2D the same with t = (-n_y, n_x) and scalar rotations. These are the
standard 2D 6x6 and 3D 12x12 matrices rotated to the global frame (checked in the tests against
the textbook local matrices).
"""

import numpy as np
import taichi as ti

vec2 = ti.types.vector(2, ti.f64)
vec3 = ti.types.vector(3, ti.f64)


@ti.func
def end_forces_2d(n: vec2, l: ti.f64, ea: ti.f64, ei: ti.f64, ui: vec2, ri: ti.f64, uj: vec2,
                  rj: ti.f64):
    """2D end forces: returns (F_i, M_i, F_j, M_j) for displacements u and rotations r."""
    t = ti.Vector([-n[1], n[0]])
    d = uj - ui
    c = 6.0 * ei / (l * l)
    f_i = -(ea / l) * n.dot(d) * n - (12.0 * ei / (l * l * l)) * t.dot(d) * t + c * (ri + rj) * t
    m_i = -c * t.dot(d) + (ei / l) * (4.0 * ri + 2.0 * rj)
    m_j = -c * t.dot(d) + (ei / l) * (2.0 * ri + 4.0 * rj)
    return f_i, m_i, -f_i, m_j


@ti.func
def end_forces_3d(n: vec3, l: ti.f64, ea: ti.f64, ei: ti.f64, gj: ti.f64, ui: vec3, ri: vec3,
                  uj: vec3, rj: vec3):
    """3D end forces: returns (F_i, M_i, F_j, M_j)."""
    d = uj - ui
    c = 6.0 * ei / (l * l)
    dq = d - n.dot(d) * n
    f_i = -(ea / l) * n.dot(d) * n - (12.0 * ei / (l * l * l)) * dq - c * n.cross(ri + rj)
    a = 4.0 * ri + 2.0 * rj
    b = 2.0 * ri + 4.0 * rj
    tw = (gj / l) * n.dot(ri - rj)
    m_i = -c * n.cross(d) + tw * n + (ei / l) * (a - n.dot(a) * n)
    m_j = -c * n.cross(d) - tw * n + (ei / l) * (b - n.dot(b) * n)
    return f_i, m_i, -f_i, m_j


def breaking_terms(eps, dtheta, inv_eps_cr, inv_theta_cr):
    """The two terms of P = (<eps>+ / eps_cr)^2 + |dtheta| / theta_cr: (a, b), P = a + b.

    Written with abs and arithmetic only (<x>+ = (x + |x|) / 2, exact in floating point), so
    the same code is a Taichi function (breaking_terms_ti, in the kernels) and a numpy one (on
    arrays, for the outputs).
    """
    e = 0.5 * (eps + abs(eps)) * inv_eps_cr
    return e * e, abs(dtheta) * inv_theta_cr


breaking_terms_ti = ti.func(breaking_terms)


def breaking_index(eps, dtheta, inv_eps_cr, inv_theta_cr):
    """P of each beam (numpy arrays of its strain, rotation jump and 1/eps_cr, 1/theta_cr)."""
    a, b = breaking_terms(eps, dtheta, inv_eps_cr, inv_theta_cr)
    return a + b


@ti.func
def critical_factor(eps1: ti.f64, dtheta1: ti.f64, inv_eps_cr: ti.f64, inv_theta_cr: ti.f64,
                    inverse_p: ti.i32) -> ti.f64:
    """Load factor at which P = (<eps>+/eps_cr)^2 + |dtheta|/theta_cr reaches 1 under u = lambda u1.

    exact: lambda = 2 / (b + sqrt(b^2 + 4a)); inverse-P (the paper's form): 1 / (a + b);
    inf when a = b = 0 (a beam that never breaks, e.g. steel with 1/eps_cr = 1/theta_cr = 0).
    """
    a, b = breaking_terms_ti(eps1, dtheta1, inv_eps_cr, inv_theta_cr)
    lam = ti.math.inf
    if a > 0.0 or b > 0.0:
        if inverse_p:
            lam = 1.0 / (a + b)
        else:
            lam = 2.0 / (b + ti.sqrt(b * b + 4.0 * a))
    return lam


def element_matrices(dim: int, normal, length, ea, ei, gj):
    """Global-frame element matrices (B, 2 nd, 2 nd), numpy, from the same closed form.

    Dof order per beam: particle i then j; per particle (ux, uy, rz) in 2D,
    (ux, uy, uz, rx, ry, rz) in 3D. A 2D beam is the 3D one with n_z = 0, restricted.
    """
    import numpy as np

    normal = np.asarray(normal, dtype=np.float64)
    b = len(length)
    n = np.zeros((b, 3))
    n[:, :dim] = normal
    l = np.asarray(length, dtype=np.float64)[:, None, None]
    ea, ei, gj = (np.asarray(x, dtype=np.float64)[:, None, None] for x in (ea, ei, gj))
    nn = n[:, :, None] * n[:, None, :]
    q = np.eye(3)[None] - nn
    s = np.zeros((b, 3, 3))                       # s @ v = n x v
    s[:, 0, 1], s[:, 0, 2], s[:, 1, 2] = -n[:, 2], n[:, 1], -n[:, 0]
    s -= s.transpose(0, 2, 1)
    c = 6.0 * ei / l**2
    kuu = ea / l * nn + 12.0 * ei / l**3 * q
    krr_d = gj / l * nn + 4.0 * ei / l * q
    krr_o = -gj / l * nn + 2.0 * ei / l * q
    blocks = {  # (row block, col block): matrix; blocks: 0 u_i, 1 r_i, 2 u_j, 3 r_j
        (0, 0): kuu, (0, 2): -kuu, (2, 2): kuu,
        (0, 1): -c * s, (0, 3): -c * s, (2, 1): c * s, (2, 3): c * s,
        (1, 1): krr_d, (1, 3): krr_o, (3, 3): krr_d,
    }
    if dim == 3:
        k = np.zeros((b, 12, 12))
        for (r, col), m in blocks.items():
            k[:, 3 * r:3 * r + 3, 3 * col:3 * col + 3] = m
            if r != col:
                k[:, 3 * col:3 * col + 3, 3 * r:3 * r + 3] = m.transpose(0, 2, 1)
        return k
    # 2D: the entries of the 3D matrix on the dofs (ux, uy, rz) of each end, copied straight in
    pos = {0: 0, 1: 1, 5: 2, 6: 3, 7: 4, 11: 5}          # 3D dof -> 2D dof
    k = np.zeros((b, 6, 6))
    for (r, col), m in blocks.items():
        for a in range(3):
            for e in range(3):
                i, j = pos.get(3 * r + a), pos.get(3 * col + e)
                if i is not None and j is not None:
                    k[:, i, j] = m[:, a, e]
                    if r != col:
                        k[:, j, i] = m[:, a, e]
    return k


# ---------------------------------------------------------------- bilinear steel, secant steps
YIELD_TOL = 0.02     # largest relative stress error of a secant step against the bilinear curve


def yield_switch_strain(stage: np.ndarray, eps_y: np.ndarray, tol: float = YIELD_TOL) -> np.ndarray:
    """|strain| at which a steel beam at secant ``stage`` takes its next step: eps_y (1 + d)^k
    with d = tol / (1 - tol), so that consecutive secants differ by at most tol in stress."""
    return eps_y * (1.0 + tol / (1.0 - tol)) ** stage


def secant_ratio(stage: np.ndarray, eps_y: np.ndarray, hardening: np.ndarray,
                 tol: float = YIELD_TOL) -> np.ndarray:
    """E_k / E_s of a steel beam at secant ``stage`` (0: elastic): the secant through the
    bilinear curve sigma = f_y + E_h (eps - eps_y) at the stage's switch strain. On the strains
    it covers, [switch(k - 1), switch(k)], it stays below the curve by at most tol."""
    stage = np.asarray(stage)
    ratio = secant_at(yield_switch_strain(stage, eps_y, tol), eps_y, hardening)
    return np.where(stage == 0, 1.0, ratio)


def secant_at(eps, eps_y, hardening):
    """E_k / E_s of the secant through the bilinear curve at the switch strain ``eps`` (arrays
    or floats, elementwise): secant_ratio's formula."""
    return (eps_y + hardening * (eps - eps_y)) / eps


def switch_factors(count: int, tol: float = YIELD_TOL) -> list[float]:
    """(1 + d)^k for the stages k < count, as floats: yield_switch_strain(k, eps_y) is eps_y
    times the k-th (the power is elementwise, so each is the value a call at that stage gives)."""
    return ((1.0 + tol / (1.0 - tol)) ** np.arange(count)).tolist()

