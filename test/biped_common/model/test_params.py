"""PlaneParams / PlaneState / ContactForces validation and derived values."""

from __future__ import annotations

import math

import pytest

from biped_common.model import (
    DEFAULT_BODY_INERTIA_KGM2,
    DEFAULT_FOOT_MASS_KG,
    Contact,
    ContactForces,
    PlaneParams,
    PlaneState,
)


def test_defaults_are_table_1_plus_stated_inertia_and_foot_mass():
    p = PlaneParams()
    assert (p.body_mass_kg, p.com_distance_m, p.foot_half_length_m) == (4.0, 0.15, 0.06)
    assert p.body_inertia_kgm2 == DEFAULT_BODY_INERTIA_KGM2 == 0.15
    assert p.foot_mass_kg == DEFAULT_FOOT_MASS_KG == 0.12
    assert p.ankle_height_m == 0.0
    assert p.gravity_moment_nm == pytest.approx(4.0 * 9.81 * 0.15)
    assert p.total_weight_n == pytest.approx(4.12 * 9.81)
    assert p.foot_inertia_about_com_kgm2 == pytest.approx(0.12 * 0.12**2 / 12)
    # The default inertia is a physical rigid body: above a point mass at the CoM.
    assert p.body_inertia_kgm2 > p.body_mass_kg * p.com_distance_m**2


@pytest.mark.parametrize(
    ('field', 'value', 'words'),
    [
        ('body_mass_kg', 0.0, 'body_mass_kg must be > 0'),
        ('body_mass_kg', math.nan, 'body_mass_kg must be finite'),
        ('com_distance_m', -0.1, 'com_distance_m must be > 0'),
        ('body_inertia_kgm2', 0.05, 'below M L^2'),
        ('body_inertia_kgm2', math.inf, 'body_inertia_kgm2 must be finite'),
        ('foot_mass_kg', -1.0, 'foot_mass_kg must be >= 0'),
        ('foot_half_length_m', 0.0, 'foot_half_length_m must be > 0'),
        ('ankle_height_m', -0.01, 'ankle_height_m must be >= 0'),
        ('gravity_mps2', 0.0, 'gravity_mps2 must be > 0'),
        ('foot_inertia_kgm2', -1.0, 'foot_inertia_kgm2 must be >= 0'),
        ('fall_foot_angle_rad', 2.0, 'must be < pi/2'),
        ('body_mass_kg', '4', 'must be a real number'),
    ],
)
def test_bad_params_raise_with_the_field_name(field, value, words):
    with pytest.raises(ValueError, match=words.replace('^', r'\^')):
        PlaneParams(**{field: value})


def test_bilateral_must_be_bool():
    with pytest.raises(ValueError, match='bilateral_contact'):
        PlaneParams(bilateral_contact=1)


def test_state_validation():
    assert PlaneState(0.1, 0.0).contact is Contact.FLAT
    assert PlaneState(0.1, 0.0, 0.05, 0.1, Contact.ON_TOE).body_angle_rad == pytest.approx(0.15)
    with pytest.raises(ValueError, match='FLAT state needs foot_angle_rad == 0'):
        PlaneState(0.0, 0.0, 0.1, 0.0, Contact.FLAT)
    with pytest.raises(ValueError, match='ON_TOE needs foot_angle_rad >= 0'):
        PlaneState(0.0, 0.0, -0.1, 0.0, Contact.ON_TOE)
    with pytest.raises(ValueError, match='ON_HEEL needs foot_angle_rad <= 0'):
        PlaneState(0.0, 0.0, 0.1, 0.0, Contact.ON_HEEL)
    with pytest.raises(ValueError, match='theta_rad must be finite'):
        PlaneState(math.nan, 0.0)
    with pytest.raises(ValueError, match='contact must be a Contact'):
        PlaneState(0.0, 0.0, contact=7)


def test_contact_forces_cop_is_eq_16():
    f = ContactForces(heel_n=10.0, toe_n=30.0, tangential_n=0.0)
    assert f.total_n == 40.0
    assert f.cop_m(0.06) == pytest.approx(0.06 * (30.0 - 10.0) / 40.0)
    assert math.isnan(ContactForces(0.0, 0.0, 0.0).cop_m(0.06))
