"""The MAVLink link of a trial: telemetry out, the peer's commands in, the .tlog, pacing and lockstep.

The loop calls `MavlinkLink.tick` at every guidance tick, before the guidance step, with the onboard state and the
guidance's message handler (`OffboardGuidance.handle`, or None when guidance is not offboard). In one tick:

1. the tick's telemetry goes out (LOCAL_POSITION_NED last) and into the .tlog;
2. what the peer has sent is parsed, checked and handed to guidance (`landsim.mavlink.inbound`), answered with
   COMMAND_ACK or STATUSTEXT;
3. lockstep: the link waits for the peer's turn to end: a SET_POSITION_TARGET_LOCAL_NED or a SYSTEM_TIME whose
   time_boot_ms is this tick's (or later). Everything the peer sent before that applies at this tick, so a
   deterministic peer gives a deterministic trial, whatever the machine's speed. Without lockstep, with a peer
   attached, the link sleeps until the wall clock catches up with simulated time / ``realtime``; with no peer it
   does not wait at all.
4. a peer that closes its TCP connection, or stays silent for ``peer_timeout_s`` of wall time, is lost: guidance
   gets an `OffboardCommand` "link_lost" (its failsafe) and the link stops waiting for it.

The .tlog is [8-byte big-endian µs timestamp][packet] repeated (what pymavlink, mavlogdump and MAVExplorer read),
stamped with simulated time since the start of the trial; it holds the packets sent and those taken from the peer.
"""
from __future__ import annotations

import struct
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from landsim.core.errors import ConfigError
from landsim.core.messages import OffboardCommand
from landsim.mavlink.codec import Packer, Signing, key_from_text
from landsim.mavlink.codec import mavlink2 as M
from landsim.mavlink.inbound import Handler, Inbound, is_lockstep_reply
from landsim.mavlink.telemetry import LandingTargetForm, OnboardState, Telemetry
from landsim.mavlink.transport import Transport, bind_warning, parse_url

TLOG = "trial.tlog"
_STAMP = struct.Struct(">Q")
#: With no peer heard yet, packets are sent once this many bytes are queued (under a 1500-byte MTU).
BATCH_BYTES = 1200
#: With no peer heard yet, the socket is read every this many ticks (twice a second at 10 Hz), not at every one.
POLL_IDLE_TICKS = 5
#: Signature timestamps count 10 µs units from 2015-01-01 (the MAVLink signing epoch), in seconds since 1970.
SIGNING_EPOCH_S = 1420070400


@dataclass(frozen=True)
class LinkOptions:
    """How a trial's MAVLink link runs.

    Attributes:
        url: connection string (`landsim.mavlink.transport.parse_url`), or None for the .tlog alone.
        tlog: .tlog path, or None for none.
        key: MAVLink 2 signing secret (32 bytes), or None.
        realtime: with a peer attached and no lockstep, simulated seconds per wall second (> 0).
        lockstep: wait for the peer's turn at every guidance tick.
        landing_target: LANDING_TARGET in PX4's position form or ArduPilot's angle form.
        wait_s: wall time `wait_for_peer` waits for a first message (s).
        peer_timeout_s: wall time of silence after which the peer is lost (s).
        sysid, compid: this vehicle's system id and component id (MAV_COMP_ID_AUTOPILOT1).
        params: the read-only parameters PARAM_REQUEST_LIST lists.
    """

    url: str | None = None
    tlog: Path | None = None
    key: bytes | None = None
    realtime: float = 1.0
    lockstep: bool = False
    landing_target: LandingTargetForm = "position"
    wait_s: float = 30.0
    peer_timeout_s: float = 5.0
    sysid: int = 1
    compid: int = M.MAV_COMP_ID_AUTOPILOT1
    params: dict[str, float] = field(default_factory=dict)


def read_key(path: Path) -> bytes:
    """The signing secret in a key file (`landsim.mavlink.codec.key_from_text`).

    Raises:
        ConfigError: the file cannot be read or is empty.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read the MAVLink signing key: {getattr(e, 'strerror', None) or e}. Give a readable "
                          "file holding 64 hex digits or a passphrase.", path=str(path), field="--mavlink-key") from None
    if not text.strip():
        raise ConfigError("the MAVLink signing key file is empty; write 64 hex digits or a passphrase into it.",
                          path=str(path), field="--mavlink-key")
    return key_from_text(text)


class MavlinkLink:
    """One trial's link (see the module docstring).

    Args:
        opts: the options.
        n_rotors: the airframe's rotor count (HEARTBEAT type).
        home_lat_deg, home_lon_deg: the NED origin (deg).
        warn: where warnings go (default: stderr).
    """

    def __init__(self, opts: LinkOptions, n_rotors: int, home_lat_deg: float = 0.0, home_lon_deg: float = 0.0,
                 warn: Callable[[str], None] | None = None) -> None:
        if not opts.realtime > 0.0:
            raise ConfigError(f"the real-time factor must be above 0, got {opts.realtime}.", field="--realtime")
        self.opts = opts
        self._warn = warn or (lambda s: print(f"landsim: {s}", file=sys.stderr))
        signing = None
        if opts.key is not None:
            signing = Signing(opts.key, 0, int((max(time.time(), SIGNING_EPOCH_S) - SIGNING_EPOCH_S) * 1e5))
        self.packer = Packer(opts.sysid, opts.compid, signing)
        self.telemetry = Telemetry(self.packer, n_rotors, opts.landing_target, home_lat_deg, home_lon_deg)
        self.inbound = Inbound(self.packer, self.telemetry, opts.key, opts.params)
        self.transport: Transport | None = None
        if opts.url is not None:
            ep = parse_url(opts.url)
            w = bind_warning(ep)
            if w:
                self._warn(w)
            self.transport = Transport(ep)
        self._tlog = None
        if opts.tlog is not None:
            try:
                self._tlog = open(opts.tlog, "wb")  # noqa: SIM115 (closed in close())
            except OSError as e:
                raise ConfigError(f"cannot write the .tlog: {e.strerror}. Pass a writable --out DIR or --no-tlog.",
                                  path=str(opts.tlog)) from None
        self._t = 0.0
        self._state: OnboardState | None = None
        self._peer_wall: float | None = None  # wall time of the peer's last message
        self._peer_active = False
        self._lost = False
        self._wall0: float | None = None  # wall time of simulated t = 0 for the pacing
        self.packets_out = 0
        self.packets_in = 0
        self.lockstep_ticks = 0
        self._n_ticks = 0
        self._out: list[bytes] = []
        self._out_bytes = 0

    # -- the loop's hook ---------------------------------------------------------------------------------------------------
    def tick(self, st: OnboardState, handler: Handler | None) -> None:
        """One guidance tick at the onboard state ``st`` (see the module docstring)."""
        self._t, self._state = st.t, st
        self._emit(self.telemetry.tick(st))
        tr = self.transport
        if tr is None:
            return
        # With a peer, every tick's packets go at once; with none heard yet the trial runs as fast as it can, and a
        # few ticks (a few ms of wall time) share one datagram: the same packets in the same order, fewer sends.
        if self._peer_active or self._out_bytes >= BATCH_BYTES:
            self._flush()
        if self._peer_active and self.opts.lockstep:
            ms = int(round(st.t * 1e3))
            t_end = time.perf_counter() + self.opts.peer_timeout_s
            while not self._poll(handler, ms):
                left = t_end - time.perf_counter()
                if left <= 0.0 or not self._peer_active or tr.peer_closed:
                    self._lose(handler, f"no lockstep reply for {self.opts.peer_timeout_s:g} s" if left <= 0.0 else None)
                    break
                tr.wait(left)
            else:
                self.lockstep_ticks += 1
        elif self._peer_active or self._n_ticks % POLL_IDLE_TICKS == 0:  # no peer yet: listen for one now and then
            self._poll(handler)
        self._n_ticks += 1
        if self._peer_active and not self.opts.lockstep:
            if self._wall0 is None:
                self._wall0 = time.perf_counter() - st.t / self.opts.realtime
            due = self._wall0 + st.t / self.opts.realtime
            while (left := due - time.perf_counter()) > 0.0:
                if tr.wait(left):
                    self._poll(handler)
        self._check_alive(handler)

    def wait_for_peer(self, on_wait: Callable[[str], None] | None = None) -> bool:
        """Block (up to ``wait_s`` of wall time) until the peer's first message; True if it came. Offboard and
        lockstep trials call this before the clock starts."""
        tr = self.transport
        if tr is None:
            return False
        if on_wait is not None:
            on_wait(f"waiting up to {self.opts.wait_s:g} s for a MAVLink peer on {tr.ep}")
        t_end = time.perf_counter() + self.opts.wait_s
        st = self._state or OnboardState(0.0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "hold")
        self._state = st
        next_hb = 0.0
        while not self._peer_active and (left := t_end - time.perf_counter()) > 0.0:
            now = time.perf_counter()
            if now >= next_hb and tr.connected:  # a udpout peer or a TCP peer hears a heartbeat while it waits
                self._emit([self.telemetry.heartbeat(st)], tlog=False)
                self._flush()
                next_hb = now + 1.0
            tr.wait(min(left, 0.2))
            self._poll(None)
        return self._peer_active

    # -- in and out --------------------------------------------------------------------------------------------------------
    def _emit(self, packets: list[bytes], tlog: bool = True) -> None:
        """Queue packets for the peer (`_flush` sends them) and write them to the .tlog."""
        if not packets:
            return
        self.packets_out += len(packets)
        if self.transport is not None:
            self._out.extend(packets)
            self._out_bytes += sum(map(len, packets))
        if tlog and self._tlog is not None:
            stamp = _STAMP.pack(int(self._t * 1e6 + 0.5))
            self._tlog.write(stamp + stamp.join(packets))  # [stamp][packet] for each packet

    def _flush(self) -> None:
        """Send the queued packets in one write."""
        if self._out:
            self.transport.send(b"".join(self._out))
            self._out.clear()
            self._out_bytes = 0

    def _poll(self, handler: Handler | None, lockstep_ms: int | None = None) -> bool:
        """Take what has arrived; True if it holds the lockstep reply for the tick of ``lockstep_ms``."""
        data = self.transport.recv()
        return self.feed(data, handler, lockstep_ms) if data else False

    def feed(self, data: bytes, handler: Handler | None, lockstep_ms: int | None = None) -> bool:
        """Parse and answer ``data`` (bytes from the peer) at the current onboard state; True if it holds the
        lockstep reply for the tick of ``lockstep_ms``. The robustness tests feed malformed bytes here."""
        inb = self.inbound
        msgs = inb.parse(data)
        if not msgs:
            return False
        self._peer_wall = time.perf_counter()
        if not self._peer_active and not self._lost:
            self._peer_active = True
        st = self._state
        if st is None:
            st = self._state = OnboardState(self._t, (1.0, 0.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, "hold")
        reply = False
        for m in msgs:
            self.packets_in += 1
            if self._tlog is not None:
                self._tlog.write(_STAMP.pack(int(self._t * 1e6 + 0.5)) + bytes(m.get_msgbuf()))
            self._emit(inb.handle(m, st, handler))
            if lockstep_ms is not None and is_lockstep_reply(m, lockstep_ms, inb.commander):
                reply = True
        if self.transport is not None:
            self._flush()
        return reply

    def _check_alive(self, handler: Handler | None) -> None:
        tr = self.transport
        if tr is None or not self._peer_active:
            return
        if tr.peer_closed:
            tr.peer_closed = False
            self._lose(handler, "the peer closed the connection")
        elif self._peer_wall is not None and time.perf_counter() - self._peer_wall > self.opts.peer_timeout_s:
            self._lose(handler, f"no message from the peer for {self.opts.peer_timeout_s:g} s")

    def _lose(self, handler: Handler | None, why: str | None) -> None:
        """The peer is gone: tell guidance (its failsafe), stop waiting for it."""
        if not self._peer_active:
            return
        why = why or "the peer closed the connection"
        self._peer_active, self._lost = False, True
        self.inbound.counts["link_lost"] += 1
        self._emit(self.telemetry.text(f"MAVLink peer lost: {why}", M.MAV_SEVERITY_WARNING))
        self._flush()
        if handler is not None:
            handler(OffboardCommand(self._t, "link_lost"))

    # -- the end -------------------------------------------------------------------------------------------------------------
    def stats(self) -> dict:
        """Packets out and in, the commander, and the count of each kind of inbound packet (docs/mavlink.md)."""
        c = self.inbound.commander
        return {"packets_out": self.packets_out, "packets_in": self.packets_in, "lockstep_ticks": self.lockstep_ticks,
                "commander": None if c is None else {"sysid": c[0], "compid": c[1]},
                "inbound": dict(sorted(self.inbound.counts.items()))}

    def close(self) -> None:
        """Close the socket and the .tlog (its packets are all on disk after this)."""
        if self.transport is not None:
            self._flush()
            self.transport.close()
            self.transport = None
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None

    def __enter__(self) -> MavlinkLink:
        return self

    def __exit__(self, *exc) -> None:  # noqa: ANN002
        self.close()


__all__ = ["MavlinkLink", "LinkOptions", "read_key", "TLOG"]
