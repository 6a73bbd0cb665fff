"""ISO 5167-2 orifice equations against independently published values.

Reference values (source): the test suite of the ``fluids`` library by Caleb Bell
(CalebBell/fluids, ``tests/test_flow_meter.py``), which implements ISO 5167-2:2003
independently of thermid; the expansibility value is noted there as "tested against a
value in the standard". Values used:

* C (Reader-Harris/Gallagher) for D = 73.91 mm, d = 22.2 mm, rho = 1.1645909036 kg/m3,
  mu = 1.85861753095e-5 Pa s, m = 0.124431876 kg/s: corner 0.6000085121444034,
  D-D/2 0.5988219225153976, flange 0.5990042535666878; and flange 0.5990326277163659 for
  rho = 1.165, mu = 1.85e-5, m = 0.12.
* expansibility for D = 73.9 mm, d = 22.2 mm, p1 = 1e5 Pa, p2 = 9.9e4 Pa, kappa = 1.4:
  0.9974739057343425.
* iterated mass flow (differential_pressure_meter_solver, ISO 5167 orifice, D and D/2
  taps) for D = 73.66 mm, d = 50 mm, p1 = 2e5 Pa, p2 = 1.83e5 Pa, rho = 999.1 kg/m3,
  mu = 1.1e-3 Pa s, kappa = 1.33: 7.702338035732167 kg/s.
* flow equation with fixed C = 0.5988, eps = 0.9975 (D = 73.9 mm, d = 22.2 mm,
  dp = 1000 Pa, rho = 1.1646): 0.01120390943807026 kg/s, also recomputed by hand below.
"""

import math

import numpy as np
import pytest

from thermid.ident.orifice import (
    air_density_ideal_gas,
    air_viscosity_sutherland,
    expansibility_factor,
    manometer_dp_Pa,
    orifice_mass_flow,
    reader_harris_gallagher_cd,
)

REL = 2e-3  # the brief's 0.2 %


@pytest.mark.parametrize("tap,ref", [("corner", 0.6000085121444034),
                                     ("D-D/2", 0.5988219225153976),
                                     ("flange", 0.5990042535666878)])
def test_rhg_discharge_coefficient(tap, ref):
    D, d, mu, m = 0.07391, 0.0222, 0.0000185861753095, 0.124431876
    re = 4 * m / (math.pi * mu * D)
    assert reader_harris_gallagher_cd(d / D, re, D, tap) == pytest.approx(ref, rel=REL)
    re2 = 4 * 0.12 / (math.pi * 1.85e-5 * D)
    assert reader_harris_gallagher_cd(d / D, re2, D, "flange") == pytest.approx(
        0.5990326277163659, rel=REL)


def test_expansibility():
    eps = expansibility_factor(0.0222 / 0.0739, 1000.0, 1.0e5, 1.4)
    assert eps == pytest.approx(0.9974739057343425, rel=REL)


def test_iterative_mass_flow_matches_published_solver():
    qm, cd, it = orifice_mass_flow(17000.0, 0.05, 0.07366, 999.1, 0.0011, 2.0e5,
                                   kappa=1.33, tapping="D-D/2")
    assert float(qm) == pytest.approx(7.702338035732167, rel=REL)
    assert 1 < it < 20
    # the converged point is a fixed point: recompute C from its own Re_D by hand
    re = 4 * float(qm) / (math.pi * 0.0011 * 0.07366)
    assert float(cd) == pytest.approx(float(reader_harris_gallagher_cd(0.05 / 0.07366, re,
                                                                       0.07366, "D-D/2")), rel=1e-9)


def test_flow_equation_by_hand():
    beta = 0.0222 / 0.0739
    hand = 0.5988 / math.sqrt(1 - beta**4) * 0.9975 * math.pi / 4 * 0.0222**2 * math.sqrt(
        2 * 1000.0 * 1.1646)
    assert hand == pytest.approx(0.01120390943807026, rel=1e-6)
    # the solver obeys the same equation with its own converged C and eps
    qm, cd, _ = orifice_mass_flow(1000.0, 0.0222, 0.0739, 1.1646, 1.85e-5, 1.0e5)
    eps = expansibility_factor(beta, 1000.0, 1.0e5)
    own = float(cd) / math.sqrt(1 - beta**4) * eps * math.pi / 4 * 0.0222**2 * math.sqrt(
        2 * 1000.0 * 1.1646)
    assert float(qm) == pytest.approx(own, rel=1e-9)


def test_air_properties_and_manometer():
    assert float(air_viscosity_sutherland(0.0)) == pytest.approx(1.716e-5)
    assert float(air_viscosity_sutherland(20.0)) == pytest.approx(1.81e-5, rel=5e-3)
    assert float(air_density_ideal_gas(20.0, 101325.0)) == pytest.approx(1.204, rel=2e-3)
    assert float(manometer_dp_Pa(10.0, 826.0, 1.2)) == pytest.approx(824.8 * 9.80665 * 0.01)
    q_pa, _, _ = orifice_mass_flow(manometer_dp_Pa(25.0, 826.0, 1.2041), 0.065, 0.0956)
    q_mm, _, _ = orifice_mass_flow(25.0, 0.065, 0.0956, dp_unit="mm_oil")
    assert float(q_mm) == pytest.approx(float(q_pa), rel=1e-4)


def test_zero_and_vector_flow():
    qm, cd, _ = orifice_mass_flow(np.array([0.0, 100.0, 400.0]), 0.065, 0.0956)
    assert qm[0] == 0.0 and np.isnan(cd[0])
    assert qm[2] / qm[1] == pytest.approx(2.0, rel=0.02)  # ~ sqrt(dp); C, eps vary a little
