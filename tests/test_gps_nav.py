import math

import numpy as np

from landsim.core.messages import GpsSample
from landsim.estimator.gps_nav import GpsNav, GpsNavConfig


def test_tracks_an_accelerating_vehicle_with_white_gps_noise():
    rng = np.random.default_rng(0)
    cfg = GpsNavConfig(gps_pos_sigma=0.3, gps_alt_sigma=0.3, gps_vel_sigma=0.05)
    g = 9.81
    nav = GpsNav(cfg, g, (0, 0, -10), (0, 0, 0))
    dt = 0.02
    errs, sig = [], []
    for k in range(1, 3000):
        t = k * dt
        a = np.array([0.5 * math.sin(0.3 * t), 0.3 * math.cos(0.2 * t), 0.0])
        p = np.array([-0.5 / 0.09 * math.sin(0.3 * t) + 0.5 / 0.3 * t, 0.3 / 0.04 * (1 - math.cos(0.2 * t)), -10.0])
        v = np.array([-0.5 / 0.3 * math.cos(0.3 * t) + 0.5 / 0.3, 0.3 / 0.2 * math.sin(0.2 * t), 0.0])
        f_b = a - np.array([0, 0, g]) + rng.normal(0, 0.05, 3)  # level vehicle: body = world axes
        nav.predict(t, f_b, (1.0, 0.0, 0.0, 0.0), dt)
        if k % 10 == 0:
            nav.update_gps(GpsSample(t, p + rng.normal(0, 0.3, 3), v + rng.normal(0, 0.05, 3), 0.3, 0.05))
        if k > 500:
            errs.append(nav.state().p_w - p)
            sig.append(nav.state().sigma_p)
    errs, sig = np.array(errs), np.array(sig)
    # The filter beats the raw fixes and its σ is honest (normalised errors of order one).
    assert np.sqrt((errs[:, :2] ** 2).mean()) < 0.2
    z = errs / sig
    assert 0.5 < np.sqrt((z**2).mean()) < 1.5
