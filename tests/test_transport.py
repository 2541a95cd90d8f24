"""Connection strings: loopback unless an address is named, a warning for a bind beyond it, clear errors."""
from __future__ import annotations

import pytest

from landsim.core.errors import ConfigError
from landsim.mavlink.transport import Endpoint, Transport, bind_warning, is_loopback, parse_url


@pytest.mark.parametrize("url,want", [
    ("udpin:14550", Endpoint("udpin", "127.0.0.1", 14550)),
    ("udpin::14550", Endpoint("udpin", "127.0.0.1", 14550)),
    ("tcpin:5760", Endpoint("tcpin", "127.0.0.1", 5760)),
    ("udpout:14550", Endpoint("udpout", "127.0.0.1", 14550)),
    ("udpout:10.0.0.2:14550", Endpoint("udpout", "10.0.0.2", 14550)),
    ("tcp:127.0.0.1:5760", Endpoint("tcp", "127.0.0.1", 5760)),
])
def test_a_missing_host_is_loopback(url, want):
    assert parse_url(url) == want


def test_binding_beyond_loopback_warns_and_loopback_does_not():
    assert bind_warning(parse_url("udpin:14550")) is None
    assert bind_warning(parse_url("tcpin:localhost:5760")) is None
    w = bind_warning(parse_url("udpin:0.0.0.0:14550"))
    assert w is not None and "0.0.0.0" in w and "--mavlink-key" in w
    assert bind_warning(parse_url("udpout:10.0.0.2:14550")) is None  # sending out binds nothing
    assert is_loopback("127.0.0.2") and is_loopback("::1") and not is_loopback("192.168.1.5")


@pytest.mark.parametrize("url", ["serial:/dev/ttyUSB0", "udpin", "udpin:abc", "tcpin:1.2.3.4:0", "udp:1.2.3.4:99999"])
def test_a_bad_connection_string_names_the_option_and_the_forms(url):
    with pytest.raises(ConfigError, match="--mavlink.*udpout:HOST:PORT"):
        parse_url(url)


def test_a_port_in_use_is_a_clear_error():
    a = Transport(Endpoint("udpin", "127.0.0.1", 0))  # port 0: any free port
    port = a._sock.getsockname()[1]
    b = Transport(Endpoint("tcpin", "127.0.0.1", 0))
    tport = b._listen.getsockname()[1]
    try:
        with pytest.raises(ConfigError, match="cannot open the MAVLink link"):
            Transport(parse_url(f"tcpin:127.0.0.1:{tport}"))
        with pytest.raises(ConfigError, match="cannot open the MAVLink link tcp:127.0.0.1:1"):
            Transport(parse_url("tcp:127.0.0.1:1"), connect_timeout_s=0.2)
    finally:
        a.close()
        b.close()
    assert port > 0
