"""``kneetrack stream FILE --url ws://HOST:PORT/ws/sessions/ID/ingest --token TOKEN [--rate 1.0]``:
replay a recorded file as a sensor gateway would (see docs/protocol.md)."""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys

from kneetrack.errors import InputError
from kneetrack.io.options import SYNC_MODES


def _read(args: argparse.Namespace):
    """The recording to replay: one file, or a --thigh/--shank pair, read like `kneetrack process` does;
    with --side both, both knees (a native bilateral CSV, or the four sensor files)."""
    from kneetrack.cli.convert import input_files
    from kneetrack.io.bilateral import bilateral_files, is_bilateral_csv, load_bilateral
    from kneetrack.io.loaders import load_recording
    from kneetrack.io.options import ReadOptions

    four = {r: getattr(args, r, None) for r in ("left_thigh", "left_shank", "right_thigh", "right_shank")}
    if args.side == "both" or any(four.values()):
        if args.side not in (None, "both"):
            raise InputError(f"four sensor files are both knees; leave out --side {args.side} (or say --side both).")
        options = ReadOptions(format=args.format or "auto", columns=args.columns, acc_unit=args.acc_unit,
                              gyr_unit=args.gyr_unit, sync=args.sync)
        rec, _report = load_bilateral(bilateral_files(args.file, four), options)
        return rec
    if args.file and is_bilateral_csv(args.file):
        raise InputError(f"{args.file} holds both knees (a native bilateral CSV): add --side both, and stream it "
                         "to a session of both knees.")
    options = ReadOptions(format=args.format or "auto", side=args.side or "right", columns=args.columns,
                          acc_unit=args.acc_unit, gyr_unit=args.gyr_unit, sync=args.sync)
    rec, _report = load_recording(input_files(args.file, args.thigh, args.shank), options)
    return rec


def _print_event(ev: dict) -> None:
    kind = ev.get("type")
    if kind == "error":
        print(f"kneetrack stream: server: {ev.get('message')}", file=sys.stderr)
    elif kind == "gap":
        print(f"kneetrack stream: server reports missing packets {ev.get('first_missing_seq')}.."
              f"{ev.get('last_missing_seq')}", file=sys.stderr)
    elif kind == "reconnecting":
        print(f"kneetrack stream: connection lost ({ev.get('reason')}); reconnecting and resuming", file=sys.stderr)
    elif kind == "time_offset":
        print(f"kneetrack stream: the session already holds later samples; shifting device time by "
              f"{ev['time_offset_s']:+.3f} s", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    from kneetrack.service.live.gateway import Gateway

    for url in args.url:
        if not url.startswith(("ws://", "wss://")):
            raise InputError(f"--url must be a WebSocket URL like ws://127.0.0.1:8000/ws/sessions/1/ingest, got {url!r}.")
    if args.rate < 0:
        raise InputError("--rate must be 0 (as fast as possible) or a positive speed factor (1 = real time).")
    rec = _read(args)
    gw = Gateway(rec, args.url, rate=args.rate, packet_ms=args.packet_ms, binary=args.binary, side=args.side,
                 retries=args.retries, drop_after_packets=args.drop_after, on_event=_print_event,
                 token=args.token or os.environ.get("KNEETRACK_TOKEN") or None)
    try:
        report = asyncio.run(gw.run())
    except ConnectionError as exc:
        print(f"kneetrack stream: error: {exc}", file=sys.stderr)
        return 1
    summary = {
        "samples": report.n_samples, "packets": report.n_packets, "packets_sent": report.packets_sent,
        "reconnects": report.reconnects, "first_seq": report.first_seq, "last_acked_seq": report.last_acked_seq,
        "server_n_samples": report.server_n_samples, "gaps": len(report.gaps), "errors": len(report.errors),
        "elapsed_s": round(report.elapsed_s, 3),
    }
    print(json.dumps(summary))
    complete = report.last_acked_seq is not None and report.last_acked_seq >= report.first_seq + report.n_packets - 1
    return 0 if complete else 1


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "stream", help="replay a recording to a live session as a sensor gateway would",
        description="Replay FILE to a live session's ingest WebSocket in packets, in real time by default. "
                    "Reconnects and resumes from the last acknowledged packet if the connection drops.")
    p.add_argument("file", nargs="?", help="recording (native kneetrack CSV or any format `kneetrack process` "
                   "reads); or give --thigh and --shank")
    p.add_argument("--url", required=True, action="append",
                   help="ws://HOST:PORT/ws/sessions/ID/ingest; repeat it for the server processes of a club's "
                        "deployment: a failed connection moves on to the next")
    p.add_argument("--token", default=None, help="the session's gateway token (created on the live page; "
                   "default $KNEETRACK_TOKEN), sent as 'Authorization: Bearer'")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor: 1 = real time, 5 = five times faster, "
                   "0 = as fast as possible (default 1)")
    p.add_argument("--packet-ms", type=float, default=20.0, help="samples per packet, in ms of device time (default 20)")
    p.add_argument("--binary", action="store_true", help="send the compact binary frame instead of JSON")
    p.add_argument("--thigh", metavar="FILE", help="thigh sensor export (with --shank), instead of FILE")
    p.add_argument("--shank", metavar="FILE", help="shank sensor export (with --thigh)")
    p.add_argument("--format", default="auto", help="input format (default: detected from the content)")
    p.add_argument("--columns", metavar="MAP", help="column mapping for generic files (see docs/formats.md)")
    p.add_argument("--acc-unit", choices=("m/s2", "g", "mg"), help="accelerometer unit, if not the format's")
    p.add_argument("--gyr-unit", choices=("rad/s", "deg/s"), help="gyroscope unit, if not the format's")
    p.add_argument("--sync", default="auto", choices=SYNC_MODES,
                   help="how to put two sensor files on one time base (default auto)")
    p.add_argument("--side", choices=("left", "right", "both"), default=None,
                   help="measured leg (default: the session's side); both: a native bilateral CSV (or the four "
                        "--left-thigh ... --right-shank files), four sensors to a session of both knees")
    for role in ("left_thigh", "left_shank", "right_thigh", "right_shank"):
        p.add_argument("--" + role.replace("_", "-"), dest=role, metavar="FILE",
                       help=f"both knees: the {role.replace('_', ' ')} sensor's export (give all four)")
    p.add_argument("--retries", type=int, default=20, help="reconnect attempts in a row before giving up")
    p.add_argument("--drop-after", type=int, default=None, metavar="N",
                   help="testing aid: cut the connection once after N packets, then reconnect and resume")
    p.set_defaults(func=run)
