import numpy as np
import pytest

from landsim.airframes.airframe import airframe_names, hover_command, load_airframe
from landsim.core.errors import ConfigError


def test_both_airframes_ship():
    assert {"quad_x", "hexa_x"} <= set(airframe_names())


@pytest.mark.parametrize("name,n", [("quad_x", 4), ("hexa_x", 6)])
def test_rotor_layout_is_balanced(name, n):
    af = load_airframe(name)
    assert af.n_rotors == n
    # An X layout: centroid at the CG, spins cancel, every arm the same length.
    np.testing.assert_allclose(af.rotor_xy.mean(axis=0), 0.0, atol=1e-9)
    assert af.rotor_spin.sum() == 0
    r = np.linalg.norm(af.rotor_xy, axis=1)
    np.testing.assert_allclose(r, r[0])
    # Equal thrusts give pure collective: B · 1 = [n, 0, 0, 0].
    np.testing.assert_allclose(af.allocation @ np.ones(n), [n, 0, 0, 0], atol=1e-9)
    # Thrust-to-weight between 1.5 and 3, as for real camera multirotors.
    assert 1.5 < n * af.thrust_max / (af.mass * 9.81) < 3.0


def test_hover_command_gives_weight():
    af = load_airframe("quad_x")
    u = hover_command(af, 9.81)
    assert af.n_rotors * af.kT * (u * af.omega_max) ** 2 == pytest.approx(af.mass * 9.81)


def test_unknown_airframe_names_the_known_ones():
    with pytest.raises(ConfigError, match="quad_x"):
        load_airframe("octo_z")
