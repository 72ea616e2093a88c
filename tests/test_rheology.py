import numpy as np
import pytest

from flume.rheology import (
    friction_coefficient,
    granular_pressure,
    granular_viscosity,
    inertial_number,
)


def test_pressure_is_hydrostatic_in_the_bed():
    p = granular_pressure([-1e-3, 0.0, 4e-3], phi_max=0.61, rho_p=2500.0, rho_f=1000.0)
    np.testing.assert_allclose(p, [0.0, 0.0, 0.61 * 1500 * 9.81 * 4e-3])


def test_inertial_number_definition_and_undefined_at_zero_pressure():
    p = granular_pressure(2e-3, 0.61, 2500.0, 1000.0)
    i = inertial_number(10.0, p, 2e-3, 2500.0)
    assert i == pytest.approx(10.0 * 2e-3 / np.sqrt(p / 2500.0))
    assert np.isnan(inertial_number(1.0, 0.0, 2e-3, 2500.0))


def test_mu_of_i_limits_and_midpoint():
    assert friction_coefficient(0.0) == pytest.approx(0.35)
    assert friction_coefficient(1e9) == pytest.approx(0.97, rel=1e-6)
    assert friction_coefficient(0.69) == pytest.approx((0.35 + 0.97) / 2)


def test_viscosity_inverse_of_shear_rate():
    eta = granular_viscosity(0.4, 100.0, [2.0, 0.0])
    assert eta[0] == pytest.approx(20.0) and np.isnan(eta[1])
