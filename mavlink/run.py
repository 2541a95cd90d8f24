"""The link of a `landsim run`: the scenario's [mavlink] section and the command line's options, put together."""
from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path

from landsim.airframes.airframe import load_airframe
from landsim.core.errors import ConfigError
from landsim.mavlink.link import TLOG, LinkOptions, MavlinkLink, read_key
from landsim.scenarios.model import Scenario


def link_params(sc: Scenario, lockstep: bool) -> dict[str, float]:
    """The read-only parameters a ground station lists (PARAM_REQUEST_LIST): a few that say how the trial runs."""
    g = sc.guidance
    return {"LS_GUIDANCE_HZ": sc.rates.guidance_hz, "LS_LOCKSTEP": float(lockstep),
            "LS_OFB_TIMEOUT": g.offboard_timeout_s, "LS_OFB_HOLD": g.offboard_hold_s}


@contextlib.contextmanager
def open_link(sc: Scenario, out: Path, *, url: str | None, key_file: Path | None = None, realtime: float = 1.0,
              lockstep: bool | None = None, landing_target: str | None = None, wait_s: float = 30.0,
              tlog: bool = True) -> Iterator[MavlinkLink | None]:
    """The run's link (None with neither a URL nor a .tlog), closed on exit.

    Args:
        sc: the scenario ([mavlink] gives the defaults of ``lockstep`` and ``landing_target``).
        out: the run's directory (``trial.tlog`` goes there).
        url: connection string, or None.
        key_file: signing key file, or None.
        realtime: pacing factor with a peer attached.
        lockstep, landing_target: None for the scenario's.
        wait_s: wall time to wait for the peer in an offboard or lockstep trial (s).
        tlog: write ``out/trial.tlog``.

    Raises:
        ConfigError: a bad option (the message names it).
    """
    if key_file is not None and url is None:
        raise ConfigError("a signing key needs a link: add --mavlink URL, or drop --mavlink-key.", field="--mavlink-key")
    if not realtime > 0.0:
        raise ConfigError(f"must be above 0 (1 is real time), got {realtime}.", field="--realtime")
    if not wait_s >= 0.0:
        raise ConfigError(f"must be 0 or more seconds, got {wait_s}.", field="--mavlink-wait")
    if url is None and sc.guidance.mode == "offboard":
        print(f"landsim: warning: '{sc.scenario.name}' is offboard but has no --mavlink link: no program can take "
              f"control; the vehicle holds, then lands after {sc.guidance.offboard_start_s:g} s", file=sys.stderr)
    if url is None and not tlog:
        yield None
        return
    ls = sc.mavlink.lockstep if lockstep is None else lockstep
    opts = LinkOptions(url=url, tlog=out / TLOG if tlog else None, key=None if key_file is None else read_key(key_file),
                       realtime=realtime, lockstep=ls, landing_target=landing_target or sc.mavlink.landing_target,  # type: ignore[arg-type]
                       wait_s=wait_s, params=link_params(sc, ls))
    link = MavlinkLink(opts, load_airframe(sc.scenario.airframe).n_rotors, sc.scenario.home_lat_deg,
                       sc.scenario.home_lon_deg)
    try:
        yield link
    finally:
        link.close()


__all__ = ["open_link", "link_params"]
