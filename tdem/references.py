"""Engineering references a run is measured against: transformed sections, Eurocode 2 and fib Model
Code 2010 crack spacing and width, the EC2 shear resistance V_Rc, beam theory, code_aster SSNL119.

SI units throughout (m, m^2, Pa, N); no Taichi, no lattice: plain formulas on floats.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EC2_K1, EC2_K2, EC2_KT = 0.8, 1.0, 0.6     # high bond bars; pure tension; short-term loading
MC2010_K, MC2010_BETA, MC2010_TAU = 1.0, 0.6, 1.8    # cover factor; short-term; tau_bms / f_ctm
KAPPA = 5.0 / 6.0                          # shear coefficient of a rectangle
# code_aster SSNL119 (the Pera beam): (mid-span deflection m, total load N), steel plasticity
SSNL119 = ((1.0e-3, 35e3), (14.0e-3, 221e3), (26.8e-3, 242e3))
# The Pera (1973) test itself as code_aster stores it beside SSNL119 (astest/ssnl119b.py,
# val_exp): (mid-span deflection m, central load N), the first point the test's zero offset
PERA_TEST = ((-0.3185e-3, 0.0), (3.44555e-3, 59.156e3), (5.1896e-3, 80.512e3), (6.93354e-3, 99.728e3),
             (11.0627e-3, 139.448e3), (15.8988e-3, 179.168e3), (18.7009e-3, 199.88e3), (49.4508e-3, 235.36e3))
# The same record's strain of the tension steel (third column of val_exp): (deflection m, strain)
PERA_TEST_STEEL_STRAIN = ((-0.3185e-3, 0.0), (3.44555e-3, 4.3175e-4), (5.1896e-3, 4.1754e-4),
                          (6.93354e-3, 8.3099e-4), (11.0627e-3, 1.2757e-3), (15.8988e-3, 2.0344e-3),
                          (18.7009e-3, 2.5815e-3), (49.4508e-3, 2.12e-2))
# The Pera beam as built (m): code_aster's documentation of SSNL119, V6.02.119 (2002 text, figure
# 1.1: 5.4 m long, 5.0 m between the supports, HA8 stirrups every 100 mm, 20 mm cover, the HA32
# axes 44 mm from the soffit and the sides); the top HA8 where astest/ssnl119a.comm's fibres put
# them (32 mm below the top, 34 mm from the sides); plate widths are the scenes' own choice
PERA_BEAM = {"length": 5.4, "span": 5.0, "height": 0.5, "width": 0.2, "support": 0.2,
             "bottom_y": 0.044, "bottom_z": 0.044, "top_y": 0.468, "top_z": 0.034,
             "stirrup_spacing": 0.1, "stirrup_phi": 0.008, "support_plate": 0.1, "load_plate": 0.2}


def transformed_axial_stiffness(e_c: float, a_c: float, e_s: float, a_s: float,
                                length: float) -> float:
    """(E_c A_c + (E_s - E_c) A_s) / L (N/m), A_c the gross concrete section."""
    return (e_c * a_c + (e_s - e_c) * a_s) / length


def ec2_shear_resistance(b: float, d: float, a_sl: float, f_ck: float) -> float:
    """Eurocode 2 6.2.2 (1), no shear reinforcement, no axial force, gamma_c = 1 (N):
    V = 0.18 k (100 rho_l f_ck[MPa])^(1/3) b d, k = min(1 + sqrt(200 mm / d), 2), rho_l <= 0.02."""
    k = min(1.0 + np.sqrt(0.2 / d), 2.0)
    rho_l = min(a_sl / (b * d), 0.02)
    return float(0.18 * k * (100.0 * rho_l * f_ck / 1e6) ** (1.0 / 3.0) * b * d * 1e6)


def ec2_crack_spacing(cover: float, phi: float, rho_eff: float, k1: float = EC2_K1,
                      k2: float = EC2_K2) -> float:
    """Eurocode 2 (7.11): s_r,max = 3.4 c + 0.425 k1 k2 phi / rho_eff (m)."""
    return 3.4 * cover + 0.425 * k1 * k2 * phi / rho_eff


def ec2_strain_difference(sigma_s, f_ct: float, rho_eff: float, alpha_e: float, e_s: float,
                          k_t: float = EC2_KT):
    """Eurocode 2 (7.9): eps_sm - eps_cm = max(sigma_s - k_t f_ct / rho_eff (1 + alpha_e rho_eff),
    0.6 sigma_s) / E_s."""
    sigma_s = np.asarray(sigma_s, float)
    return np.maximum(sigma_s - k_t * f_ct / rho_eff * (1 + alpha_e * rho_eff), 0.6 * sigma_s) / e_s


def ec2_crack_width(sigma_s, cover: float, phi: float, f_ct: float, rho_eff: float,
                    alpha_e: float, e_s: float):
    """Eurocode 2 (7.8): w_k = s_r,max (eps_sm - eps_cm) (m)."""
    return ec2_crack_spacing(cover, phi, rho_eff) * ec2_strain_difference(
        sigma_s, f_ct, rho_eff, alpha_e, e_s)


def mc2010_transfer_length(cover: float, phi: float, rho_eff: float) -> float:
    """fib Model Code 2010 (7.6-4): l_s,max = k c + f_ctm / (4 tau_bms) phi / rho_eff with
    tau_bms = 1.8 f_ctm (short-term), k = 1: l_s,max = c + phi / (7.2 rho_eff) (m)."""
    return MC2010_K * cover + phi / (4.0 * MC2010_TAU * rho_eff)


def mc2010_crack_spacing(cover: float, phi: float, rho_eff: float) -> float:
    """The largest crack spacing of Model Code 2010: 2 l_s,max (m)."""
    return 2.0 * mc2010_transfer_length(cover, phi, rho_eff)


def mc2010_crack_width(sigma_s, cover: float, phi: float, f_ct: float, rho_eff: float,
                       alpha_e: float, e_s: float):
    """Model Code 2010 (7.6-3, 7.6-5), no shrinkage: w_d = 2 l_s,max (sigma_s - beta sigma_sr)
    / E_s, sigma_sr = f_ctm / rho_eff (1 + alpha_e rho_eff), beta = 0.6 (m)."""
    sigma_sr = f_ct / rho_eff * (1.0 + alpha_e * rho_eff)
    strain = (np.asarray(sigma_s, float) - MC2010_BETA * sigma_sr) / e_s
    return mc2010_crack_spacing(cover, phi, rho_eff) * np.maximum(strain, 0.0)


def ec2_effective_height(h: float, d: float, x: float | None = None) -> float:
    """Eurocode 2 7.3.2 (3): h_c,ef = min(2.5 (h - d), (h - x) / 3, h / 2) (m); without x (a
    member in tension) min(2.5 (h - d), h / 2)."""
    cap = h / 2.0 if x is None else min(h / 2.0, (h - x) / 3.0)
    return min(2.5 * (h - d), cap)


def ec2_equivalent_diameter(diameters) -> float:
    """Eurocode 2 (7.12): phi_eq = sum phi^2 / sum phi over the bars (m)."""
    phi = np.asarray(diameters, float)
    return float(np.sum(phi * phi) / np.sum(phi))


def code_crack_widths(sigma_s: float, cover: float, phi: float, f_ct: float, rho_eff: float,
                      alpha_e: float, e_s: float, bending: bool) -> dict:
    """Eurocode 2 s_r,max (7.11, k2 = 0.5 in bending, 1.0 in tension) and w_k = s_r,max
    (eps_sm - eps_cm) (7.8); Model Code 2010 2 l_s,max and w_d (7.6-3): m."""
    k2 = 0.5 if bending else 1.0
    s_r_max = ec2_crack_spacing(cover, phi, rho_eff, k2=k2)
    strain = float(ec2_strain_difference(sigma_s, f_ct, rho_eff, alpha_e, e_s))
    return {"ec2_k2": k2, "ec2_s_r_max": s_r_max, "ec2_w_k": s_r_max * strain,
            "mc2010_s_r_max": mc2010_crack_spacing(cover, phi, rho_eff),
            "mc2010_w_d": float(mc2010_crack_width(sigma_s, cover, phi, f_ct, rho_eff, alpha_e, e_s))}


@dataclass(frozen=True)
class Section:
    """Transformed rectangular section b x h with bar layers ((y from the bottom face, area), ...)."""

    b: float
    h: float
    e_c: float
    nu_c: float
    e_s: float
    bars: tuple

    @property
    def n(self) -> float:
        return self.e_s / self.e_c

    @property
    def area(self) -> float:
        return self.b * self.h + (self.n - 1) * sum(a for _, a in self.bars)

    @property
    def centroid(self) -> float:
        return (self.b * self.h * self.h / 2 + (self.n - 1) * sum(y * a for y, a in self.bars)) / self.area

    @property
    def inertia(self) -> float:
        yc = self.centroid
        return (self.b * self.h ** 3 / 12 + self.b * self.h * (self.h / 2 - yc) ** 2 +
                (self.n - 1) * sum(a * (y - yc) ** 2 for y, a in self.bars))

    def flexibility(self, span: float) -> tuple[float, float]:
        """Mid-span deflection per unit central load (m/N): bending L^3 / (48 E I_tr) and shear
        L / (4 kappa G A) with G = E / (2 (1 + nu)), A = b h, kappa = 5/6."""
        g = self.e_c / (2 * (1 + self.nu_c))
        return span ** 3 / (48 * self.e_c * self.inertia), span / (4 * KAPPA * g * self.b * self.h)

    def stiffness(self, span: float) -> float:
        """Central load per mid-span deflection (N/m), bending and shear in series."""
        return 1.0 / sum(self.flexibility(span))

    def cracking_load(self, span: float, f_t: float) -> float:
        """P_cr = 4 M_cr / L with M_cr = f_t I_tr / y_bottom (the centroid's height) (N)."""
        return 4 * f_t * self.inertia / self.centroid / span


    def cracked(self) -> tuple[float, float]:
        """(c, I_II): the depth of the compression zone from the top face and the cracked
        transformed inertia about it (state II: no concrete in tension; bars below the neutral
        axis at n, bars above it at n - 1, as they displace concrete), m and m^4."""
        n, h = self.n, self.h
        c = h / 2
        for _ in range(len(self.bars) + 1):      # bars change side at most once each
            w = [(n if h - y > c else n - 1) * a for y, a in self.bars]
            # b c^2 / 2 = sum w_i (d_i - c): the first moment about the neutral axis is zero
            s1, s2 = sum(w), sum(wi * (h - y) for wi, (y, _) in zip(w, self.bars))
            c_new = (-s1 + np.sqrt(s1 * s1 + 2 * self.b * s2)) / self.b
            if c_new == c:
                break
            c = c_new
        w = [(n if h - y > c else n - 1) * a for y, a in self.bars]
        return c, self.b * c ** 3 / 3 + sum(wi * (h - y - c) ** 2 for wi, (y, _) in zip(w, self.bars))

    def ec2_deflection(self, span: float, load: float, f_ct: float, beta: float = 1.0) -> float:
        """Mid-span deflection (m) of the simply supported section under a central load by
        Eurocode 2's interpolation between the uncracked and the cracked state (7.4.3,
        (7.18)-(7.19)): curvature zeta M / (E_c I_II) + (1 - zeta) M / (E_c I_I) with
        zeta = 1 - beta (M_cr / M)^2 where M > M_cr = f_ct I_I / y_bottom, else 0 (beta 1: a
        single short-term load; beta 0: the bare cracked section, no tension stiffening), elastic
        steel; plus the uncracked shear term of ``flexibility``. In closed form, with
        M = P x / 2 and x_cr = 2 M_cr / P: (P / 2 E_c) [x_cr^3 / 3 I_I + ((L/2)^3 - x_cr^3) / 3 I_II]
        - beta (2 M_cr^2 / E_c P) (1 / I_II - 1 / I_I) (L/2 - x_cr)."""
        i1, (_, i2) = self.inertia, self.cracked()
        m_cr = f_ct * i1 / self.centroid
        half = span / 2
        xc = min(2 * m_cr / load, half)
        bend = load / (2 * self.e_c) * (xc ** 3 / (3 * i1) + (half ** 3 - xc ** 3) / (3 * i2))
        bend -= beta * 2 * m_cr ** 2 / (self.e_c * load) * (1 / i2 - 1 / i1) * (half - xc)
        return bend + load * self.flexibility(span)[1]

    def ec2_load(self, span: float, deflection: float, f_ct: float, beta: float = 1.0) -> float:
        """The central load (N) at which ``ec2_deflection`` reaches ``deflection`` (it grows with
        the load)."""
        from scipy.optimize import brentq
        k = self.stiffness(span)
        return float(brentq(lambda p: self.ec2_deflection(span, p, f_ct, beta) - deflection,
                            0.5 * k * deflection * 1e-3, 2 * k * deflection, xtol=1e-9, rtol=1e-12))


def ssnl119_load(deflection: float) -> float | None:
    """SSNL119's total load at a mid-span deflection, linear between its points (None outside)."""
    d, p = (np.array(v) for v in zip(*SSNL119))
    if not d[0] <= deflection <= d[-1]:
        return None
    return float(np.interp(deflection, d, p))


def pera_test_load(deflection: float) -> float | None:
    """Pera's measured central load at a mid-span deflection (PERA_TEST as stored, its zero offset
    included), linear between the points (None outside them)."""
    d, p = (np.array(v) for v in zip(*PERA_TEST))
    if not d[0] <= deflection <= d[-1]:
        return None
    return float(np.interp(deflection, d, p))


def pera_test_yield_deflection(eps_y: float) -> float:
    """The mid-span deflection (m) at which Pera's tension steel reaches the strain ``eps_y``
    (PERA_TEST_STEEL_STRAIN, linear between the points past its last decrease)."""
    d, e = (np.array(v) for v in zip(*PERA_TEST_STEEL_STRAIN))
    k = int(np.flatnonzero(e >= eps_y)[0])
    return float(d[k - 1] + (eps_y - e[k - 1]) / (e[k] - e[k - 1]) * (d[k] - d[k - 1]))


def flexural_load(a_s: float, f_y: float, d: float, b: float, f_c: float, span: float) -> float:
    """Central load at which a simply supported rectangular section of width b reaches its
    yield moment, the concrete in compression as a rectangular block (N):
    a = A_s f_y / (0.85 f_c b), M_y = A_s f_y (d - a/2), P = 4 M_y / span."""
    a = a_s * f_y / (0.85 * f_c * b)
    return 4.0 * a_s * f_y * (d - a / 2.0) / span


# Eurocode 2, Table 3.1: (f_ck, f_ck,cube) of the normal strength classes C12/15 to C50/60, MPa
EC2_STRENGTH_CLASSES = ((12, 15), (16, 20), (20, 25), (25, 30), (30, 37), (35, 45), (40, 50),
                        (45, 55), (50, 60))


def ec2_peak_strain(f_cm: float) -> float:
    """Eurocode 2, Table 3.1: the strain at the compressive peak, eps_c1 = 0.7 f_cm^0.31 per
    mille (f_cm in MPa), at most 2.8 per mille; returned as a strain."""
    return min(0.7 * (f_cm / 1e6) ** 0.31, 2.8) * 1e-3


# the cube (150 mm) to cylinder (150 x 300 mm) strength ratio over C20/25 to C50/60: (min, max)
CUBE_TO_CYLINDER = (min(c / f for f, c in EC2_STRENGTH_CLASSES[2:]),
                    max(c / f for f, c in EC2_STRENGTH_CLASSES[2:]))


def mc2010_fracture_energy(f_cm: float) -> float:
    """fib Model Code 2010, eq. 5.1-9: G_F = 73 f_cm^0.18 (J/m^2, f_cm in Pa, read in MPa): the
    fracture energy of a normal concrete of mean compressive strength f_cm."""
    return float(73.0 * (f_cm / 1e6) ** 0.18)


def mc2010_softening_stress(w, g_f: float, f_ctm: float) -> np.ndarray:
    """fib Model Code 2010, eq. 5.1-10 and 5.1-11: the bilinear stress-crack opening law of
    concrete in tension, sigma = f_ctm (1 - 0.8 w / w_1) up to w_1 = G_F / f_ctm, then
    f_ctm (0.25 - 0.05 w / w_1) down to zero at w_c = 5 G_F / f_ctm (w in m, Pa)."""
    w = np.asarray(w, float)
    w1 = g_f / f_ctm
    return np.where(w <= w1, f_ctm * (1.0 - 0.8 * w / w1),
                    np.maximum(f_ctm * (0.25 - 0.05 * w / w1), 0.0))


def mc2010_crack_opening(g_f: float, f_ctm: float) -> float:
    """fib Model Code 2010, eq. 5.1-11: w_c = 5 G_F / f_ctm (m), the crack opening at which the
    bilinear softening law carries no more stress."""
    return 5.0 * g_f / f_ctm


# ---------------------------------------------------------------- concrete under other stress states
EC2_SPLIT = 0.9          # Eurocode 2, 3.1.2 (8): f_ct = 0.9 f_ct,sp (splitting tensile strength)
KUPFER_EQUIBIAXIAL = 1.16   # Kupfer, Hilsdorf and Rusch (1969): sigma_1 = sigma_2 at 1.16 f_c
F_CK_MARGIN = 8e6           # fib Model Code 2010, eq. 5.1-1: f_cm = f_ck + 8 MPa


def kupfer_biaxial(ratio: float) -> float:
    """Kupfer and Gerstle (1973), the biaxial compression envelope of plain concrete: the larger
    principal compression at failure over f_c, (1 + 3.65 a) / (1 + a)^2, with the smaller one
    a times it (0 <= a <= 1; the third principal stress zero: plane stress). 1 at a = 0, 1.1625 at
    a = 1 (Kupfer, Hilsdorf and Rusch's equibiaxial 1.16), largest (1.257) at a = 1.65 / 3.65."""
    if not 0.0 <= ratio <= 1.0:
        raise ValueError(f"ratio {ratio!r}: must be in [0, 1]")
    return (1.0 + 3.65 * ratio) / (1.0 + ratio) ** 2


def mc2010_biaxial_ratio(f_cm: float) -> float:
    """fib Model Code 2010, 5.1.5.1: the equibiaxial compressive strength f_c2c = (1.2 - f_ck /
    1000) f_ck (f_ck in MPa): the ratio f_c2c / f_c = 1.2 - f_ck / 1000, here with the mean
    strengths (f_ck = f_cm - 8 MPa, eq. 5.1-1, read in MPa)."""
    return 1.2 - (f_cm - F_CK_MARGIN) / 1e6 / 1000.0


def mc2010_flexural_strength(f_ctm: float, h: float) -> float:
    """fib Model Code 2010 (5.1-8): f_ctm,fl = f_ctm (1 + 0.06 h_b^0.7) / (0.06 h_b^0.7), h_b the
    beam's depth in mm (h in m), Pa."""
    a = 0.06 * (1e3 * h) ** 0.7
    return float(f_ctm * (1.0 + a) / a)


def splitting_strength(f_ct: float) -> float:
    """The splitting tensile strength f_ct,sp = f_ct / 0.9 (EC2 3.1.2 (8)), Pa."""
    return f_ct / EC2_SPLIT


def ec2_block_load(a_s: float, f_y: float, d: float, b: float, f_c: float, span: float,
                   alpha_cc: float = 1.0) -> float:
    """Central load at which a simply supported rectangular section reaches its yield moment
    with Eurocode 2's rectangular stress block (3.1.7 (3), f_ck <= 50 MPa: lambda = 0.8,
    eta = 1), the steel at f_y (N): x = A_s f_y / (lambda eta alpha_cc f_c b),
    M = A_s f_y (d - lambda x / 2), P = 4 M / span; alpha_cc = 1 with mean strengths. Pass
    span = L - c for the moment at the edge of a load plate of width c."""
    x = a_s * f_y / (0.8 * alpha_cc * f_c * b)
    return 4.0 * a_s * f_y * (d - 0.4 * x) / span


# ---------------------------------------------------------------- bond of ribbed bars (MC2010 6.1.1)
MC2010_BOND_ALPHA = 0.4           # Table 6.1-1, every column
MC2010_BOND_RESIDUAL = 0.4        # tau_bf / tau_bmax: pull-out, and splitting with stirrups
MC2010_BOND_S = {"good": (1.0e-3, 2.0e-3), "other": (1.8e-3, 3.6e-3)}   # pull-out s1, s2 (m)
MC2010_ETA2 = {"good": 1.0, "other": 0.7}


def mc2010_bond_strength_pullout(f_cm: float, condition: str = "good") -> float:
    """Model Code 2010 Table 6.1-1, pull-out: tau_bmax = 2.5 sqrt(f_cm) in good bond conditions,
    1.25 sqrt(f_cm) in all others (f_cm and tau in Pa, the formula in MPa)."""
    return (2.5 if condition == "good" else 1.25) * np.sqrt(f_cm / 1e6) * 1e6


def mc2010_bond_strength_splitting(f_cm: float, phi: float, c_min: float, c_max: float,
                                   condition: str = "good", k_m_k_tr: float = 0.0) -> float:
    """Model Code 2010 (6.1-5): tau_bu,split = eta_2 6.5 (f_cm / 25)^0.25 (25 / phi)^0.2
    ((c_min / phi)^0.33 (c_max / c_min)^0.1 + k_m K_tr), f_cm in MPa, phi in mm, eta_2 1.0
    in good bond conditions, 0.7 in others (SI in and out: Pa, m)."""
    eta = MC2010_ETA2[condition]
    return float(eta * 6.5 * (f_cm / 25e6) ** 0.25 * (25e-3 / phi) ** 0.2
                 * ((c_min / phi) ** 0.33 * (c_max / c_min) ** 0.1 + k_m_k_tr) * 1e6)


def mc2010_bond_parameters(f_cm: float, phi: float, failure: str = "pull-out",
                           condition: str = "good", confinement: str = "unconfined",
                           c_clear: float | None = None, c_min: float | None = None,
                           c_max: float | None = None, k_m_k_tr: float = 0.0) -> dict:
    """The parameters of Model Code 2010's bond stress-slip law (6.1-1 to 6.1-4, Table 6.1-1) for
    ribbed bars, elastic steel: {"tau_max", "s1", "s2", "s3", "alpha", "tau_f"} (Pa, m).

    pull-out: tau_max from ``mc2010_bond_strength_pullout``, s1 = 1.0 / 1.8 mm, s2 = 2.0 / 3.6 mm
    (good / other), s3 = c_clear (the clear distance between the ribs), tau_f = 0.4 tau_max;
    splitting: tau_max = tau_bu,split (6.1-5), s1 = s2 = the slip at which the pull-out curve
    reaches it, s1,PO (tau_bu,split / tau_bmax,PO)^(1/alpha); s3 = 1.2 s1 and tau_f = 0
    unconfined, s3 = 0.5 c_clear and tau_f = 0.4 tau_max with stirrups; alpha = 0.4."""
    s1_po, s2_po = MC2010_BOND_S[condition]
    tau_po = mc2010_bond_strength_pullout(f_cm, condition)
    if failure == "pull-out":
        return {"tau_max": tau_po, "s1": s1_po, "s2": s2_po, "s3": c_clear,
                "alpha": MC2010_BOND_ALPHA, "tau_f": MC2010_BOND_RESIDUAL * tau_po}
    tau = mc2010_bond_strength_splitting(f_cm, phi, c_min, c_max, condition, k_m_k_tr)
    s1 = s1_po * (tau / tau_po) ** (1.0 / MC2010_BOND_ALPHA)
    confined = confinement == "stirrups"
    return {"tau_max": tau, "s1": s1, "s2": s1, "s3": 0.5 * c_clear if confined else 1.2 * s1,
            "alpha": MC2010_BOND_ALPHA, "tau_f": MC2010_BOND_RESIDUAL * tau if confined else 0.0}


def mc2010_bond_stress(s, tau_max: float, s1: float, s2: float, s3: float, alpha: float,
                       tau_f: float):
    """Model Code 2010 (6.1-1 to 6.1-4): the bond stress (Pa) at slip |s| (m): tau_max (s/s1)^alpha
    up to s1, tau_max to s2, linear to tau_f at s3, tau_f beyond."""
    s = np.abs(np.asarray(s, float))
    rise = tau_max * (np.minimum(s, s1) / s1) ** alpha
    fall = tau_max - (tau_max - tau_f) * (s - s2) / (s3 - s2) if s3 > s2 else np.full_like(s, tau_f)
    return np.where(s <= s1, rise, np.where(s <= s2, tau_max, np.where(s <= s3, fall, tau_f)))
