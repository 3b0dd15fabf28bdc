"""Eqs. 11-15: the knee angle sign is positive in flexion, for left and right legs."""

import numpy as np
import pytest

from kneetrack.knee_angle import knee_flexion_eq15_arccos, knee_flexion_from_verticals, vertical_from_roll_pitch
from kneetrack.rotations import rot_x, rot_y, rot_z


def test_eq11_is_third_column_of_rx_ry():
    phi, th = 0.3, -0.5
    assert np.allclose(vertical_from_roll_pitch(phi, th), (rot_x(phi) @ rot_y(th) @ rot_z(0.7))[:, 2])


@pytest.mark.parametrize("eta_deg", [0.0, 5.0, 45.0, 90.0, 130.0, -8.0])
@pytest.mark.parametrize("hip_deg", [-20.0, 0.0, 35.0])
def test_flexion_positive_and_known(eta_deg, hip_deg):
    """Thigh flexed at the hip by hip_deg, shank = thigh @ rot_x(-eta): eq. 15 returns eta.
    The JCS is the same for both legs (X right), so this holds for left and right."""
    R_thigh = rot_x(np.radians(hip_deg))
    R_shank = R_thigh @ rot_x(-np.radians(eta_deg))
    r1, r2 = R_thigh[:, 2], R_shank[:, 2]
    assert np.degrees(knee_flexion_from_verticals(r1, r2)) == pytest.approx(eta_deg, abs=1e-9)
    if abs(eta_deg) > 1e-6:
        assert np.degrees(knee_flexion_eq15_arccos(r1, r2)) == pytest.approx(eta_deg, abs=1e-6)


@pytest.mark.parametrize("side_sign", [1.0, -1.0])  # right leg abducts with -1, left with +1
def test_flexion_sign_independent_of_abduction_side(side_sign):
    R_thigh = rot_x(np.radians(20)) @ rot_y(side_sign * np.radians(10))
    R_shank = R_thigh @ rot_x(-np.radians(60))
    eta = np.degrees(knee_flexion_from_verticals(R_thigh[:, 2], R_shank[:, 2]))
    assert 55 < eta < 65
