"""tdem.references against numbers worked by hand (the working is in each docstring)."""
import numpy as np
import pytest

from tdem import references as ref

# A tie-like case: cover c = 40 mm, phi = 16 mm, rho_eff = 0.02, f_ct = 2.6 MPa, alpha_e = 6,
# E_s = 200 GPa, sigma_s = 300 MPa.
C, PHI, RHO, F_CT, ALPHA_E, E_S = 0.040, 0.016, 0.02, 2.6e6, 6.0, 200e9


def test_transformed_axial_stiffness():
    """E_c = 30 GPa, A_c = 0.1 m^2, E_s = 200 GPa, A_s = 1e-3 m^2, L = 2 m:
    (30e9 x 0.1 + 170e9 x 1e-3) / 2 = (3e9 + 0.17e9) / 2 = 1.585e9 N/m."""
    assert ref.transformed_axial_stiffness(30e9, 0.1, 200e9, 1e-3, 2.0) == pytest.approx(1.585e9, rel=1e-12)


def test_ec2_crack_spacing():
    """s_r,max = 3.4 c + 0.425 k1 k2 phi / rho_eff = 3.4 x 0.04 + 0.425 x 0.8 x 1.0 x 0.016 / 0.02
    = 0.136 + 0.272 = 0.408 m."""
    assert ref.ec2_crack_spacing(C, PHI, RHO) == pytest.approx(0.408, rel=1e-12)


def test_ec2_strain_difference_and_width():
    """k_t f_ct / rho (1 + alpha_e rho) = 0.6 x 2.6e6 / 0.02 x 1.12 = 87.36 MPa;
    sigma_s = 300 MPa: (300 - 87.36) / 200e3 = 1.0632e-3 (above 0.6 sigma_s / E_s = 0.9e-3);
    w_k = 0.408 x 1.0632e-3 = 0.43379 mm. sigma_s = 150 MPa: 150 - 87.36 = 62.64 < 0.6 x 150 = 90:
    the floor, 90 / 200e3 = 0.45e-3."""
    d = ref.ec2_strain_difference([300e6, 150e6], F_CT, RHO, ALPHA_E, E_S)
    np.testing.assert_allclose(d, [1.0632e-3, 0.45e-3], rtol=1e-12)
    w = ref.ec2_crack_width(300e6, C, PHI, F_CT, RHO, ALPHA_E, E_S)
    assert w == pytest.approx(0.408 * 1.0632e-3, rel=1e-12)
    assert w == pytest.approx(4.337856e-4, rel=1e-9)


def test_mc2010_spacing_and_width():
    """l_s,max = c + phi / (4 x 1.8 rho) = 0.04 + 0.016 / 0.144 = 0.04 + 0.11111 = 0.15111 m;
    s_r,max = 2 l_s,max = 0.30222 m; sigma_sr = 2.6e6 / 0.02 x 1.12 = 145.6 MPa, beta sigma_sr
    = 87.36 MPa; w_d = 0.30222 x (300 - 87.36) / 200e3 = 0.30222 x 1.0632e-3 = 0.32132 mm.
    Below beta sigma_sr (sigma_s = 80 MPa) no width."""
    assert ref.mc2010_transfer_length(C, PHI, RHO) == pytest.approx(0.04 + 0.016 / 0.144, rel=1e-12)
    assert ref.mc2010_crack_spacing(C, PHI, RHO) == pytest.approx(0.302222, rel=1e-5)
    w = ref.mc2010_crack_width([300e6, 80e6], C, PHI, F_CT, RHO, ALPHA_E, E_S)
    np.testing.assert_allclose(w, [0.302222 * 1.0632e-3, 0.0], rtol=1e-5)


def test_ec2_shear_resistance_hand_example():
    """The Pera section, 2 phi32 at d = 0.468 m, b = 0.2 m, f_ck = 39 MPa: k = 1 + sqrt(200/468)
    = 1.6537, rho_l = 1.6085e-3 / 0.0936 = 0.017185, (100 rho_l f_ck)^(1/3) = 67.02^(1/3) = 4.0618,
    V = 0.18 x 1.6537 x 4.0618 x 0.0936 MN = 113.2 kN; rho_l and k are capped at 0.02 and 2."""
    a_sl = 2 * np.pi * 0.032 ** 2 / 4
    assert ref.ec2_shear_resistance(0.2, 0.468, a_sl, 39e6) == pytest.approx(113.2e3, rel=1e-3)
    capped = ref.ec2_shear_resistance(0.2, 0.1, 1.0, 39e6)          # k = 2, rho_l = 0.02
    assert capped == pytest.approx(0.18 * 2 * (2.0 * 39) ** (1 / 3) * 0.02 * 1e6, rel=1e-12)


def test_transformed_section_and_beam_theory():
    """b x h = 0.2 x 0.5 m, E_c = 30 GPa, nu = 0.2, one layer A_s = 1e-3 m^2 at y = 0.05 m,
    E_s = 200 GPa: n = 6.6667, A_tr = 0.1 + 5.6667 x 1e-3 = 0.105667 m^2;
    y_c = (0.1 x 0.25 + 5.6667e-3 x 0.05) / 0.105667 = 0.0252833 / 0.105667 = 0.239274 m;
    I_tr = 0.2 x 0.5^3 / 12 + 0.1 x (0.25 - 0.239274)^2 + 5.6667e-3 x (0.05 - 0.239274)^2
         = 2.083333e-3 + 1.1504e-5 + 2.03007e-4 = 2.297844e-3 m^4.
    Span 2 m: bending 8 / (48 x 30e9 x 2.297844e-3) = 2.41772e-9 m/N, shear 2 / (4 x 5/6 x 12.5e9
    x 0.1) = 4.8e-10 m/N; k = 1 / 2.89772e-9 = 3.45098e8 N/m. f_t = 3 MPa: P_cr = 4 x 3e6 x
    2.297844e-3 / 0.239274 / 2 = 57.62 kN."""
    s = ref.Section(b=0.2, h=0.5, e_c=30e9, nu_c=0.2, e_s=200e9, bars=((0.05, 1e-3),))
    assert s.area == pytest.approx(0.105667, rel=1e-5)
    assert s.centroid == pytest.approx(0.239274, rel=1e-5)
    assert s.inertia == pytest.approx(2.297844e-3, rel=1e-6)
    bend, shear = s.flexibility(2.0)
    assert bend == pytest.approx(2.41772e-9, rel=1e-5) and shear == pytest.approx(4.8e-10, rel=1e-12)
    assert s.stiffness(2.0) == pytest.approx(3.45098e8, rel=1e-5)
    assert s.cracking_load(2.0, 3e6) == pytest.approx(57.620e3, rel=1e-4)
    plain = ref.Section(b=0.2, h=0.5, e_c=30e9, nu_c=0.2, e_s=200e9, bars=())
    assert plain.inertia == pytest.approx(0.2 * 0.5 ** 3 / 12, rel=1e-12) and plain.centroid == 0.25


def test_ssnl119_curve():
    """The three published points; linear between them: at 7.5 mm, 35 + (221 - 35) x 6.5 / 13
    = 128 kN; outside the points none."""
    assert ref.SSNL119[1] == (14.0e-3, 221e3)
    assert ref.ssnl119_load(7.5e-3) == pytest.approx(128e3, rel=1e-12)
    assert ref.ssnl119_load(30e-3) is None


def test_flexural_load():
    """phi 10 mm (A_s = 78.540 mm^2), f_y = 500 MPa: T = 39.270 kN; b = 0.1 m, f_c = 39 MPa:
    a = 39270 / (0.85 x 39e6 x 0.1) = 39270 / 3.315e6 = 11.846 mm; d = 0.17 m: z = 0.17 - 0.005923
    = 0.164077 m, M_y = 39270 x 0.164077 = 6443.3 N m; L = 0.96 m: P = 4 x 6443.3 / 0.96
    = 26847 N. Half the span: twice the load."""
    a_s = np.pi * 0.010 ** 2 / 4
    assert ref.flexural_load(a_s, 500e6, 0.17, 0.1, 39e6, 0.96) == pytest.approx(26847.0, rel=1e-4)
    assert ref.flexural_load(a_s, 500e6, 0.17, 0.1, 39e6, 0.48) == pytest.approx(2 * 26847.0, rel=1e-4)


def test_cracked_section_of_a_singly_reinforced_rectangle():
    """One bar layer: b c^2 / 2 = n A_s (d - c), so c = (-nA + sqrt((nA)^2 + 2 b nA d)) / b and
    I_II = b c^3 / 3 + n A_s (d - c)^2 (b 0.3, h 0.6, d 0.55, A_s 2e-3, n = 200 / 30)."""
    sec = ref.Section(b=0.3, h=0.6, e_c=30e9, nu_c=0.2, e_s=200e9, bars=((0.05, 2e-3),))
    na = 200 / 30 * 2e-3
    c = (-na + np.sqrt(na ** 2 + 2 * 0.3 * na * 0.55)) / 0.3
    got_c, got_i = sec.cracked()
    assert got_c == pytest.approx(c, rel=1e-12) and 0.15 < c < 0.2
    assert got_i == pytest.approx(0.3 * c ** 3 / 3 + na * (0.55 - c) ** 2, rel=1e-12)


def test_cracked_section_counts_compression_bars_at_n_minus_1():
    """A bar layer above the neutral axis displaces concrete (n - 1); the first moment of the
    cracked section about c is zero."""
    n = 200 / 30
    sec = ref.Section(b=0.3, h=0.6, e_c=30e9, nu_c=0.2, e_s=200e9, bars=((0.05, 2e-3), (0.55, 1e-3)))
    c, i2 = sec.cracked()
    assert 0.05 < c < 0.2                                    # the top bars are in compression
    moment = 0.3 * c ** 2 / 2 + (n - 1) * 1e-3 * (c - 0.05) - n * 2e-3 * (0.55 - c)
    assert abs(moment) < 1e-15
    assert i2 == pytest.approx(0.3 * c ** 3 / 3 + (n - 1) * 1e-3 * (c - 0.05) ** 2 +
                               n * 2e-3 * (0.55 - c) ** 2, rel=1e-12)


@pytest.mark.parametrize("beta", [1.0, 0.5, 0.0])
def test_ec2_deflection_is_the_integrated_curvature(beta):
    """The closed form against the unit-load integral of EC2's interpolated curvature (7.18,
    7.19) along the half span (trapezoid, 200,001 points) plus the shear term; below M_cr it is
    the uncracked section's P (L^3 / 48 E I + shear) exactly; ec2_load inverts it."""
    sec = ref.Section(b=0.2, h=0.5, e_c=37.272e9, nu_c=0.2, e_s=200e9,
                      bars=((0.032, 1.608e-3), (0.468, 1.005e-4)))
    span, f_ct = 4.944, 3.06e6
    i1, (_, i2) = sec.inertia, sec.cracked()
    m_cr = f_ct * i1 / sec.centroid
    for p in (0.5 * 4 * m_cr / span, 80e3, 220e3):
        x = np.linspace(0.0, span / 2, 200_001)
        m = p * x / 2
        zeta = np.where(m > m_cr, 1 - beta * (m_cr / np.maximum(m, 1e-300)) ** 2, 0.0)
        kappa = zeta * m / (sec.e_c * i2) + (1 - zeta) * m / (sec.e_c * i1)
        y = kappa * x / 2
        want = 2 * float(np.sum((y[1:] + y[:-1]) / 2 * np.diff(x))) + p * sec.flexibility(span)[1]
        got = sec.ec2_deflection(span, p, f_ct, beta)
        assert got == pytest.approx(want, rel=1e-6)
        if 4 * m_cr / span > p:
            assert got == pytest.approx(p * sum(sec.flexibility(span)), rel=1e-12)
        assert sec.ec2_load(span, got, f_ct, beta) == pytest.approx(p, rel=1e-9)
    assert sec.ec2_load(span, 14e-3, f_ct, 1.0) > sec.ec2_load(span, 14e-3, f_ct, 0.0)


def test_mc2010_flexural_strength_by_hand():
    """0.06 x 100^0.7 = 1.50713: 2.50713 / 1.50713 = 1.66351; 400 mm: 0.06 x 400^0.7 = 3.97740,
    4.97740 / 3.97740 = 1.25142."""
    from tdem.references import mc2010_flexural_strength, splitting_strength
    assert mc2010_flexural_strength(1.0, 0.1) == pytest.approx(1.66351, rel=1e-5)
    assert mc2010_flexural_strength(2.0, 0.4) == pytest.approx(2 * 1.25142, rel=1e-5)
    assert splitting_strength(0.9) == pytest.approx(1.0, rel=1e-15)


def test_ec2_block_and_pera_test_against_hand_values():
    """EC2's block (lambda 0.8, eta 1, alpha_cc 1) on the default beam's section, phi 10 at
    f_y 500 MPa, d 0.17 m, b 0.1 m, f_c 39 MPa, moment at the edge of a 0.1 m plate on a 0.96 m
    span, by hand: x = A_s f_y / (0.8 f_c b) = 12.587 mm, M = A_s f_y (d - 0.4 x) = 6478.2 N m,
    P = 4 M / 0.86 = 30.131 kN. Pera's test at 14 mm between its points (11.0627 mm,
    139.448 kN) and (15.8988 mm, 179.168 kN): 163.573 kN; None past its last point."""
    from tdem.references import PERA_TEST, ec2_block_load, pera_test_load
    a_s = np.pi * 0.005 ** 2
    assert ec2_block_load(a_s, 500e6, 0.17, 0.1, 39e6, 0.86) == pytest.approx(30131.0, rel=1e-4)
    assert pera_test_load(14e-3) == pytest.approx(163573.0, rel=1e-5)
    assert pera_test_load(PERA_TEST[-1][0] + 1e-3) is None


def test_pera_test_yield_deflection_by_hand():
    """Pera's tension steel reaches f_y / E = 2.0e-3 between (11.0627 mm, 1.2757e-3) and
    (15.8988 mm, 2.0344e-3): 11.0627 + (2.0 - 1.2757) / (2.0344 - 1.2757) x 4.8361 = 15.6795 mm."""
    from tdem.references import pera_test_yield_deflection
    assert pera_test_yield_deflection(400e6 / 200e9) == pytest.approx(15.6795e-3, rel=1e-4)


def test_kupfer_biaxial_envelope_by_hand():
    """Kupfer and Gerstle's envelope: uniaxial at a = 0, the equibiaxial 1.16 at a = 1, its
    largest value where d/da (1 + 3.65 a) / (1 + a)^2 = 0, a = 1.65 / 3.65 (2.65 / 1.452^2)."""
    from tdem.references import KUPFER_EQUIBIAXIAL, kupfer_biaxial
    assert kupfer_biaxial(0.0) == 1.0
    assert kupfer_biaxial(1.0) == pytest.approx(4.65 / 4, rel=1e-15)
    assert kupfer_biaxial(1.0) == pytest.approx(KUPFER_EQUIBIAXIAL, abs=0.005)
    assert kupfer_biaxial(0.1) == pytest.approx(1.365 / 1.21, rel=1e-15)
    a = 1.65 / 3.65
    assert kupfer_biaxial(a) == pytest.approx(2.65 / (1 + a) ** 2, rel=1e-15)
    assert kupfer_biaxial(a) > max(kupfer_biaxial(a - 1e-3), kupfer_biaxial(a + 1e-3))
    with pytest.raises(ValueError, match="ratio"):
        kupfer_biaxial(1.5)
