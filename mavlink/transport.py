"""The socket under a MAVLink link, from a pymavlink-style connection string.

``udpout:HOST:PORT`` sends to HOST:PORT (and hears the replies); ``udpin:HOST:PORT`` listens and answers whoever
spoke last; ``tcpin:HOST:PORT`` accepts one connection at a time; ``tcp:HOST:PORT`` connects. HOST may be left out
(``udpin:14550``, ``udpin::14550``): it is then the loopback address 127.0.0.1, so that a trial is not a door open to
the network unless the user names another address, and binding one prints a warning (`bind_warning`).

Every socket is non-blocking: `recv` returns what has arrived, `wait` blocks up to a timeout for more. A TCP peer
that closes sets `peer_closed`.
"""
from __future__ import annotations

import ipaddress
import select
import socket
import time
from dataclasses import dataclass
from typing import Literal

from landsim.core.errors import ConfigError

Kind = Literal["udpout", "udpin", "tcpin", "tcp"]
KINDS: tuple[Kind, ...] = ("udpout", "udpin", "tcpin", "tcp")
LOOPBACK = "127.0.0.1"


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string: kind, host (an address or name) and port."""

    kind: Kind
    host: str
    port: int

    @property
    def binds(self) -> bool:
        """The link listens on ``host`` (udpin, tcpin) rather than reaching out to it."""
        return self.kind in ("udpin", "tcpin")

    def __str__(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"


def parse_url(url: str) -> Endpoint:
    """``KIND:HOST:PORT`` or ``KIND:PORT`` (HOST then 127.0.0.1).

    Raises:
        ConfigError: an unknown kind, a missing or bad port (the message names ``--mavlink`` and the accepted forms).
    """
    forms = "udpout:HOST:PORT, udpin:HOST:PORT, tcpin:HOST:PORT or tcp:HOST:PORT (HOST defaults to 127.0.0.1)"
    kind, _, rest = url.partition(":")
    if kind not in KINDS or not rest:
        raise ConfigError(f"'{url}' is not a MAVLink connection string this link speaks; give {forms}.", field="--mavlink")
    host, _, port_s = rest.rpartition(":")
    try:
        port = int(port_s)
    except ValueError:
        port = -1
    if not 0 < port < 65536:
        raise ConfigError(f"'{url}' has no valid port (1-65535); give {forms}.", field="--mavlink")
    if not host and kind in ("udpout", "tcp"):
        host = LOOPBACK
    return Endpoint(kind, host or LOOPBACK, port)  # type: ignore[arg-type]


def is_loopback(host: str) -> bool:
    """Whether ``host`` names the loopback interface (an address in 127/8 or ::1, or ``localhost``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def bind_warning(ep: Endpoint) -> str | None:
    """The warning for a link that listens beyond loopback, or None."""
    if ep.binds and not is_loopback(ep.host):
        return (f"warning: the MAVLink link listens on {ep.host}:{ep.port}, not on loopback: any host that reaches it can "
                "command the vehicle (use --mavlink-key FILE to require signed commands)")
    return None


class Transport:
    """A non-blocking socket for one endpoint.

    Attributes:
        peer_closed: a TCP peer closed its connection (cleared by `take_closed`).
    """

    def __init__(self, ep: Endpoint, connect_timeout_s: float = 5.0) -> None:
        self.ep = ep
        self.peer_closed = False
        self._peer: tuple | None = None  # udp: where to send
        self._listen: socket.socket | None = None
        self._conn: socket.socket | None = None
        addr = (ep.host, ep.port)
        try:
            if ep.kind == "udpout":
                self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self._peer = (socket.gethostbyname(ep.host), ep.port)
            elif ep.kind == "udpin":
                self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self._sock.bind(addr)
            elif ep.kind == "tcpin":
                self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                self._listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self._listen.bind(addr)
                self._listen.listen(1)
                self._listen.setblocking(False)
                self._sock = None
            else:
                self._conn = self._connect(addr, connect_timeout_s)
                self._sock = None
        except OSError as e:
            raise ConfigError(f"cannot open the MAVLink link {ep}: {e.strerror or e}. Pick a free port or a reachable "
                              "address.", field="--mavlink") from None
        if self._sock is not None:
            self._sock.setblocking(False)

    @staticmethod
    def _connect(addr: tuple[str, int], timeout_s: float) -> socket.socket:
        t_end = time.monotonic() + timeout_s
        while True:
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            try:
                s.settimeout(max(0.1, t_end - time.monotonic()))
                s.connect(addr)
                s.setblocking(False)
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                return s
            except OSError:
                s.close()
                if time.monotonic() >= t_end:
                    raise
                time.sleep(0.1)

    @property
    def connected(self) -> bool:
        """There is a peer to send to (a TCP connection, or a UDP address)."""
        return self._conn is not None or self._peer is not None

    def _accept(self) -> None:
        if self._listen is not None and self._conn is None:
            try:
                c, _ = self._listen.accept()
            except (BlockingIOError, InterruptedError):
                return
            c.setblocking(False)
            c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._conn = c

    def _drop(self) -> None:
        if self._conn is not None:
            self._conn.close()
        self._conn = None
        self.peer_closed = True

    def recv(self) -> bytes:
        """Everything that has arrived (b"" if nothing)."""
        parts = []
        if self._sock is not None:  # udp
            while True:
                try:
                    data, addr = self._sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # e.g. ICMP port unreachable on a udpout nobody listens to
                    break
                if self.ep.kind == "udpin":
                    self._peer = addr
                parts.append(data)
            return b"".join(parts)
        self._accept()
        while self._conn is not None:
            try:
                data = self._conn.recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self._drop()
                break
            if not data:  # orderly close
                self._drop()
                break
            parts.append(data)
        return b"".join(parts)

    def send(self, data: bytes) -> None:
        """Send ``data`` to the peer, if there is one; a send that fails drops a TCP peer."""
        if not data:
            return
        try:
            if self._sock is not None:
                if self._peer is not None:
                    self._sock.sendto(data, self._peer)
            elif self._conn is not None:
                self._conn.sendall(data)
        except (BlockingIOError, InterruptedError):
            pass  # the peer reads too slowly: telemetry is dropped, as on a radio link
        except OSError:
            if self._conn is not None:
                self._drop()

    def wait(self, timeout_s: float) -> bool:
        """Block up to ``timeout_s`` for data (or a connection); True if some is ready."""
        s = self._sock or self._conn or self._listen
        if s is None:
            time.sleep(max(timeout_s, 0.0))
            return False
        r, _, _ = select.select([s], [], [], max(timeout_s, 0.0))
        return bool(r)

    def close(self) -> None:
        for s in (self._sock, self._conn, self._listen):
            if s is not None:
                s.close()
        self._sock = self._conn = self._listen = None


__all__ = ["Endpoint", "Transport", "parse_url", "bind_warning", "is_loopback", "LOOPBACK"]
