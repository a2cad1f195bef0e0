"""The panel method of hydro/plate_added_mass.py against exact potential-flow added masses of flat plates."""

import numpy as np
import pytest
from scipy.special import ellipe

from raybot_fmu.hydro.plate_added_mass import Piece, lateral_added_mass, plate_added_mass, trapezoid

RHO = 1000.0


def _ellipse(half_x, half_z):
    """The elliptic plate x^2/half_x^2 + z^2/half_z^2 <= 1 as one piece (square panels' aspect for a round one)."""
    def upper(x):
        return half_z * np.sqrt(np.clip(1.0 - (np.asarray(x) / half_x) ** 2, 0.0, None))
    return [Piece(-half_x, half_x, lambda x: -upper(x), upper, max(1.0, half_x / half_z))]


def _uniform(x, z):
    return np.ones_like(x)


@pytest.mark.parametrize("half_x, half_z", [(0.1, 0.1), (0.04, 0.075), (0.075, 0.02)])
def test_elliptic_plate_broadside_added_mass_is_lambs_within_1_percent(half_x, half_z):
    """Lamb §373: an elliptic plate, semi-axes a >= b, moving normal to itself has 4/3 pi rho a b^2 / E(e)."""
    a, b = max(half_x, half_z), min(half_x, half_z)
    exact = 4.0 / 3.0 * np.pi * RHO * a * b ** 2 / ellipe(1.0 - (b / a) ** 2)
    m = plate_added_mass(_ellipse(half_x, half_z), [_uniform], RHO)[0, 0]
    assert m == pytest.approx(exact, rel=0.01)


def test_circular_disc_rotating_about_a_diameter_has_the_exact_added_inertia():
    """A disc of radius R turning about a diameter (normal velocity = omega x) has 16/45 rho R^5 (Lamb §373)."""
    radius = 0.1
    m = plate_added_mass(_ellipse(radius, radius), [lambda x, z: x], RHO)[0, 0]
    assert m == pytest.approx(16.0 / 45.0 * RHO * radius ** 5, rel=0.02)


def test_long_thin_plate_tends_to_strip_theory():
    """A plate 20 times longer than high: the 3-D sway added mass is within 3 % of strip theory's pi/4 rho h^2 L."""
    length, height = 0.4, 0.02
    plate = [trapezoid(-length, 0.0, (-height / 2, height / 2), (-height / 2, height / 2), panels_along=6.0)]
    m = lateral_added_mass(plate, (-length, 0.0), RHO)
    strip = np.pi / 4 * RHO * height ** 2 * length
    assert m[1, 1] == pytest.approx(strip, rel=0.03)
    assert m[1, 1] < strip  # the ends always lower it


def test_plate_below_its_axis_couples_sway_with_roll_and_the_matrix_is_symmetric():
    """Sway of a plate centred below the x axis rolls it: M_24 = rho int mu_sway (-z) dS > 0, and M = M^T."""
    plate = [trapezoid(-0.1, 0.0, (-0.08, 0.0), (-0.08, 0.0))]
    m = lateral_added_mass(plate, (-0.1, 0.0), RHO, origin_x=0.0)
    assert m[1, 3] > 0.0 and m[1, 5] < 0.0  # centred at z < 0 and behind the origin
    np.testing.assert_allclose(m, m.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(m[np.ix_((1, 3, 5), (1, 3, 5))]) > 0.0)


def test_a_still_neighbour_raises_a_moving_segments_sway_added_mass_below_the_whole_plates():
    """The rear half moving, the front still: its sway added mass lies between the half alone and the whole plate moving."""
    front = trapezoid(-0.1, 0.0, (-0.03, 0.03), (-0.03, 0.03))
    rear = trapezoid(-0.2, -0.1, (-0.03, 0.03), (-0.03, 0.03))
    alone = lateral_added_mass([rear], (-0.2, -0.1), RHO)[1, 1]
    beside = lateral_added_mass([front, rear], (-0.2, -0.1), RHO)[1, 1]
    whole = lateral_added_mass([front, rear], (-0.2, 0.0), RHO)[1, 1]
    assert alone < beside < whole
