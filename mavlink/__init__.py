"""MAVLink: telemetry of the onboard estimates to a ground station, offboard commands from a companion program, and
a .tlog of every run (docs/mavlink.md). Between the scenarios and the loop: `sim/loop.py` calls `MavlinkLink.tick`."""
