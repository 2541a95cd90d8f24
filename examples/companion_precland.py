#!/usr/bin/env python3
"""A companion computer's precision landing over MAVLink: pymavlink and nothing else.

Usage:  python examples/companion_precland.py CONNECTION      (e.g. tcp:127.0.0.1:5760, udpin:127.0.0.1:14550)

Run it against landsim's built-in offboard trial:

    landsim run offboard-landing --mavlink tcpin:127.0.0.1:5760 &
    python examples/companion_precland.py tcp:127.0.0.1:5760

Where the pad is, it learns only from the LANDING_TARGET messages it receives, as a companion that runs the vision
elsewhere would: PX4's position form (position_valid = 1, MAV_FRAME_LOCAL_NED: the target's x, y, z) or
ArduPilot's angle form (angle_x, angle_y, distance: the line of sight (−tan angle_y, tan angle_x, 1) in body axes,
turned into NED with ATTITUDE). Its own position comes from LOCAL_POSITION_NED, as any companion's does.

What it does: once a target is seen it streams SET_POSITION_TARGET_LOCAL_NED (x, y over the target, a descent
speed on z) and asks for offboard control (MAV_CMD_DO_SET_MODE, guided); it descends only while the vehicle is
over the target within 0.2 m + 10 % of the height, faster when high; it leaves the touchdown to the vehicle's land
detector and stops when the vehicle disarms (or goes silent). It answers every LOCAL_POSITION_NED (the last message
of each of landsim's ticks) with a setpoint stamped with that message's time_boot_ms, or a SYSTEM_TIME when it has
none: in lockstep that reply is what lets the simulation go on (docs/mavlink.md).
"""
from __future__ import annotations

import math
import os
import sys
import time

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported: LANDING_TARGET's position fields are MAVLink 2 only

from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
#: SET_POSITION_TARGET_LOCAL_NED: x and y positions and the z velocity are used; the rest is ignored.
TYPE_MASK = (M.POSITION_TARGET_TYPEMASK_Z_IGNORE | M.POSITION_TARGET_TYPEMASK_VX_IGNORE
             | M.POSITION_TARGET_TYPEMASK_VY_IGNORE | M.POSITION_TARGET_TYPEMASK_AX_IGNORE
             | M.POSITION_TARGET_TYPEMASK_AY_IGNORE | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
             | M.POSITION_TARGET_TYPEMASK_YAW_IGNORE | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
TARGET_STALE_S = 1.0  # a LANDING_TARGET older than this (simulated time) is a lost target: hold


def descent_speed(h: float, err: float) -> float:
    """Descent speed (m/s, down) at height ``h`` (m) with horizontal error ``err`` (m): none until centred."""
    if err > 0.2 + 0.1 * max(h, 0.0):
        return 0.0
    return min(1.0, max(0.4, 0.25 * h))


def rel_from_angles(lt, att) -> tuple[float, float, float]:  # noqa: ANN001
    """Vehicle → target, NED (m), from ArduPilot's angle form and the attitude (ZYX Euler angles)."""
    bx, by, bz = -math.tan(lt.angle_y), math.tan(lt.angle_x), 1.0
    n = math.sqrt(bx * bx + by * by + bz * bz)
    bx, by, bz = (lt.distance * c / n for c in (bx, by, bz))
    cr, sr, cp, sp = math.cos(att.roll), math.sin(att.roll), math.cos(att.pitch), math.sin(att.pitch)
    cy, sy = math.cos(att.yaw), math.sin(att.yaw)
    # R_wb = Rz(yaw) Ry(pitch) Rx(roll), applied to the body vector
    x = cy * cp * bx + (cy * sp * sr - sy * cr) * by + (cy * sp * cr + sy * sr) * bz
    y = sy * cp * bx + (sy * sp * sr + cy * cr) * by + (sy * sp * cr - cy * sr) * bz
    z = -sp * bx + cp * sr * by + cp * cr * bz
    return x, y, z


def main(url: str) -> int:
    # retries: a tcp: connection is tried once a second for two minutes (the simulator may not be listening yet)
    conn = mavutil.mavlink_connection(url, source_system=1, source_component=M.MAV_COMP_ID_ONBOARD_COMPUTER, retries=120)
    conn.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
    vehicle = conn.wait_heartbeat(timeout=60)
    if vehicle is None:
        print("companion: no vehicle heartbeat", file=sys.stderr)
        return 1
    sysid, compid = vehicle.get_srcSystem(), vehicle.get_srcComponent()
    target = att = None
    t_target = -math.inf
    hold_xy: tuple[float, float] | None = None
    offboard_asked = streaming = was_armed = False
    last_hb = time.monotonic()
    while True:
        m = conn.recv_match(blocking=True, timeout=10)
        if m is None:
            print("companion: the vehicle went silent", file=sys.stderr)
            return 0
        kind = m.get_type()
        if kind == "HEARTBEAT" and m.get_srcSystem() == sysid and m.get_srcComponent() == compid:
            armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            if was_armed and not armed:
                print("companion: the vehicle has landed and disarmed", file=sys.stderr)
                return 0
            was_armed = was_armed or armed
        elif kind == "ATTITUDE":
            att = m
        elif kind == "LANDING_TARGET":
            target, t_target = m, m.time_usec * 1e-6
        elif kind == "STATUSTEXT":
            print(f"vehicle: {m.text}", file=sys.stderr)
        elif kind == "LOCAL_POSITION_NED":  # the end of the vehicle's tick: our turn
            t = m.time_boot_ms * 1e-3
            if time.monotonic() - last_hb >= 1.0:
                conn.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
                last_hb = time.monotonic()
            seen = target is not None and t - t_target <= TARGET_STALE_S
            if seen:
                if target.position_valid and target.frame == M.MAV_FRAME_LOCAL_NED:
                    rel = (target.x - m.x, target.y - m.y, target.z - m.z)
                elif att is not None:
                    rel = rel_from_angles(target, att)
                else:
                    rel = None
                if rel is not None:
                    hold_xy = (m.x + rel[0], m.y + rel[1])
                    vz = descent_speed(rel[2], math.hypot(rel[0], rel[1]))
            if hold_xy is None:  # nothing seen yet: the vehicle holds by itself; end our turn
                conn.mav.system_time_send(0, m.time_boot_ms)
                continue
            if not seen:
                vz = 0.0  # target lost: hold over where it was last seen
            if streaming and not offboard_asked:
                conn.mav.command_long_send(sysid, compid, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_GUIDED_ENABLED,
                                           0, 0, 0, 0, 0, 0)
                offboard_asked = True
            conn.mav.set_position_target_local_ned_send(m.time_boot_ms, sysid, compid, M.MAV_FRAME_LOCAL_NED, TYPE_MASK,
                                                        hold_xy[0], hold_xy[1], 0.0, 0.0, 0.0, vz, 0.0, 0.0, 0.0, 0.0, 0.0)
            streaming = True


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
