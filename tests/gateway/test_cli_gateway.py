"""`kneetrack gateway`'s errors are one readable line, before anything is started."""

from __future__ import annotations

import socket

import pytest

from kneetrack.cli import main


@pytest.mark.parametrize("argv, words", [
    (["gateway", "ngimu"], "give the live session's ingest address"),
    (["gateway", "ngimu", "--url", "http://x/ws"], "--url must be a WebSocket URL"),
    (["gateway", "ngimu", "--url", "ws://127.0.0.1:1/ws/sessions/1/ingest", "--thigh", "a"], "give both --thigh"),
    (["gateway", "ngimu", "--thigh-port", "8001", "--shank-port", "8001", "--url", "ws://127.0.0.1:1/x"], "must differ"),
    (["gateway", "line", "--url", "ws://127.0.0.1:1/x"], "needs --thigh ID --shank ID"),
    (["gateway", "line", "--thigh", "a", "--shank", "b", "--url", "ws://127.0.0.1:1/x"], "--udp-port PORT or --serial"),
    (["gateway", "dot", "--url", "ws://127.0.0.1:1/x"], "needs --thigh ADDRESS --shank ADDRESS"),
    (["gateway", "dot", "--thigh", "a", "--shank", "b", "--dot-rate", "100", "--url", "ws://127.0.0.1:1/x"], "--dot-rate"),
    (["gateway", "ngimu", "--url", "ws://127.0.0.1:1/x", "--rate-hz", "5"], "--rate-hz must be between 10"),
])
def test_gateway_errors(argv, words, capsys):
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("kneetrack gateway: error: ") and words in err and "\n" not in err


def test_a_port_in_use_is_told(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        rc = main(["gateway", "ngimu", "--listen", "127.0.0.1", "--thigh-port", str(port), "--shank-port", "0",
                   "--url", "ws://127.0.0.1:1/ws/sessions/1/ingest"])
    err = capsys.readouterr().err
    assert rc == 1 and f"cannot listen on UDP port {port} for the thigh NGIMU" in err
