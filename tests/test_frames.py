"""core/frames.py: the shared constants and the onboard gravity model."""
from __future__ import annotations

import pytest

from landsim.core.frames import G0, normal_gravity


def test_normal_gravity_has_wgs84s_equator_and_pole_values_and_the_free_air_gradient():
    # NIMA TR8350.2 Table 3.4: γ_e = 9.7803253359, γ_p = 9.8321849378 m/s².
    assert normal_gravity(0.0) == pytest.approx(9.7803253359, abs=1e-10)
    assert normal_gravity(90.0) == pytest.approx(9.8321849378, abs=1e-9)
    assert normal_gravity(-47.0) == normal_gravity(47.0)
    assert normal_gravity(47.3977) - normal_gravity(47.3977, 100.0) == pytest.approx(3.086e-4, rel=1e-12)
    # Standard gravity is that of about 45.5°; Zürich's (the default home) is 1.7 mm/s² more.
    assert normal_gravity(45.0) < G0 < normal_gravity(46.0)
    assert normal_gravity(47.3977) - G0 == pytest.approx(1.72e-3, abs=1e-5)
