"""A session token may begin with '-' (URL-safe base64): the commands the live page shows pass it as
``--token=T``, which argparse reads whatever the token's first character; ``--token T`` would take a
token '-abc' for an unknown option and refuse to start."""

from __future__ import annotations

import pytest

from kneetrack.cli import build_parser

URL = "ws://127.0.0.1:8000/ws/sessions/1/ingest"


@pytest.mark.parametrize("command", [["gateway", "line", "--udp-port", "9000", "--thigh", "a", "--shank", "b"],
                                     ["stream", "walk.csv"]])
def test_a_token_beginning_with_a_dash_is_read_in_the_shown_form(command):
    args = build_parser().parse_args([*command, "--url", URL, "--token=-Zx_9"])
    assert args.token == "-Zx_9"
    with pytest.raises(SystemExit):  # why the page shows the '=' form
        build_parser().parse_args([*command, "--url", URL, "--token", "-Zx_9"])
