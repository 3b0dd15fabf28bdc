"""``kneetrack gateway SOURCE --thigh ID --shank ID --url ws://HOST:PORT/ws/sessions/ID/ingest [--token T]``:
stream two real sensors to a live session (docs/gateway.md); both knees with ``--left-thigh ID
--left-shank ID --right-thigh ID --right-shank ID``; ``--list`` shows the sensors it can see."""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import sys

from kneetrack.errors import InputError


def _print_event(ev: dict) -> None:
    from kneetrack.cli.stream import _print_event as print_stream_event

    if ev.get("type") == "started":
        print(f"kneetrack gateway: all sensors delivering; streaming at {ev['rate_hz']:g} Hz", file=sys.stderr)
    else:
        print_stream_event(ev)


def _fmt(val, unit: str, digits: int = 0) -> str:
    return "-" if val is None else f"{val:.{digits}f}{unit}"


def _list(args, fam) -> int:
    from kneetrack.gateway.runner import list_sensors

    source = fam.build(args)
    own = getattr(source, "list", None)  # a source that must scan and connect (Bluetooth) lists itself
    rows = asyncio.run(own(args.list_s) if own is not None else list_sensors(source, args.list_s))
    if not rows:
        print(f"kneetrack gateway: no {fam.name} sensor heard within {args.list_s:g} s; are they on, and sending "
              "to this computer?", file=sys.stderr)
        return 1
    print(f"{'id':<32} {'role':<11} {'battery':>8} {'signal':>8} {'rate':>9}")
    for r in rows:
        print(f"{r['id']:<32} {r['role'] or '-':<11} {_fmt(r['battery_pct'], '%'):>8} "
              f"{_fmt(r['rssi_dbm'], 'dBm'):>8} {_fmt(r['rate_hz'], 'Hz', 1):>9}")
    return 0


def run(args: argparse.Namespace) -> int:
    from kneetrack.gateway.base import family, sensor_ids
    from kneetrack.gateway.runner import GatewayOptions, Runner

    fam = family(args.source)
    if args.list:
        return _list(args, fam)
    if not args.url:
        raise InputError("give the live session's ingest address: --url ws://HOST:PORT/ws/sessions/ID/ingest "
                         "(the live page shows the whole command), or --list to see the sensors.")
    for url in args.url:
        if not url.startswith(("ws://", "wss://")):
            raise InputError(f"--url must be a WebSocket URL like ws://127.0.0.1:8000/ws/sessions/1/ingest, got {url!r}.")
    ids = sensor_ids(args)  # --thigh/--shank, or the four of both knees
    if len(ids) == 4 and args.side not in (None, "both"):
        raise InputError(f"four sensors are both knees; leave out --side {args.side} (or say --side both).")
    if args.side == "both" and len(ids) != 4:
        raise InputError("--side both streams four sensors: give --left-thigh ID --left-shank ID --right-thigh ID "
                         "--right-shank ID (kneetrack gateway SOURCE --list shows the ids).")
    if args.rate_hz is not None and not 10 <= args.rate_hz <= 4000:
        raise InputError("--rate-hz must be between 10 and 4000.")
    options = GatewayOptions(urls=args.url, token=args.token or os.environ.get("KNEETRACK_TOKEN") or None,
                             thigh_id=args.thigh, shank_id=args.shank, rate_hz=args.rate_hz,
                             side="both" if len(ids) == 4 else args.side, sensor_ids=ids if len(ids) == 4 else {},
                             retries=args.retries, duration_s=args.duration,
                             sample_timing="interval_mean" if fam.name == "dot" else "at_time_stamps")
    source = fam.build(args)
    runner = Runner(options, on_event=_print_event)

    async def main():
        loop = asyncio.get_running_loop()
        task = asyncio.current_task()
        stops = []

        def on_signal():  # the first Ctrl-C sends what is left; a second one leaves at once
            stops.append(1)
            if len(stops) == 1:
                print("kneetrack gateway: stopping: sending what the sensors delivered (Ctrl-C again to leave now)",
                      file=sys.stderr)
                runner.stop()
            else:
                task.cancel()

        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, on_signal)
            except (NotImplementedError, RuntimeError):  # (Windows)
                pass
        return await runner.run(source)

    try:
        report = asyncio.run(main())
    except ConnectionError as exc:
        print(f"kneetrack gateway: error: {exc}", file=sys.stderr)
        return 1
    except asyncio.CancelledError:
        print("kneetrack gateway: left before the server had stored everything (the session has a gap at the end)",
              file=sys.stderr)
        return 130
    if report is None:
        print("kneetrack gateway: the sensors never all delivered samples; nothing was sent "
              "(kneetrack gateway SOURCE --list shows what it hears).", file=sys.stderr)
        return 1
    a = runner.aligner
    summary = {
        "rate_hz": a.rate_hz, "samples": report.n_samples, "packets": report.n_packets,
        "packets_sent": report.packets_sent, "reconnects": report.reconnects, "first_seq": report.first_seq,
        "last_acked_seq": report.last_acked_seq, "server_n_samples": report.server_n_samples,
        "gaps_left_out": a.n_gaps, "grid_samples_missing": a.n_missing_grid, "server_gaps": len(report.gaps),
        "sensors": {role: {"received": s.stats.received, "duplicates": s.stats.duplicates, "late": s.stats.late,
                           "rate_hz": s.stats.rate_hz, "drift_ppm": s.stats.drift_ppm,
                           "clock_resets": s.stats.clock_resets}
                    for role, s in a.sensors.items()},
        "elapsed_s": round(report.elapsed_s, 3),
    }
    print(json.dumps(summary))
    return 0 if report.n_packets == runner.gateway.n_acked_packets else 1


def register(subparsers) -> None:
    from kneetrack.gateway.base import families

    fams = families()
    p = subparsers.add_parser(
        "gateway", help="stream two real sensors (thigh, shank) to a live session",
        description="Receive two IMUs (" + "; ".join(f"{n}: {f.help}" for n, f in fams.items()) + "), put them "
                    "on one clock, and feed a live session's ingest WebSocket. Keeps everything until the server "
                    "acknowledges it: reconnects and resumes after a network or server drop. Ctrl-C stops it "
                    "after sending what the sensors delivered.")
    p.add_argument("source", choices=list(fams), help="sensor family")
    p.add_argument("--list", action="store_true", help="only list the sensors it can see (id, battery, rate)")
    p.add_argument("--list-s", type=float, default=3.0, help="how long --list listens/scans (default 3 s)")
    p.add_argument("--thigh", metavar="ID", help="the thigh sensor's id (as --list shows it)")
    p.add_argument("--shank", metavar="ID", help="the shank sensor's id")
    for role in ("left_thigh", "left_shank", "right_thigh", "right_shank"):
        p.add_argument("--" + role.replace("_", "-"), dest=role, metavar="ID",
                       help=f"both knees: the {role.replace('_', ' ')} sensor's id (give all four)")
    p.add_argument("--url", action="append", help="ws://HOST:PORT/ws/sessions/ID/ingest; repeat it for the "
                   "server processes of a club's deployment")
    p.add_argument("--token", default=None, help="the session's gateway token (the live page shows it; "
                   "default $KNEETRACK_TOKEN)")
    p.add_argument("--rate-hz", type=float, default=None, help="output rate (default: the faster sensor's rate)")
    p.add_argument("--side", choices=("left", "right", "both"), default=None,
                   help="measured leg (default: the session's; four sensors are both knees)")
    p.add_argument("--retries", type=int, default=10**9, help="reconnect attempts in a row before giving up "
                   "(default: never give up)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop by itself after S seconds")
    for fam in fams.values():
        fam.add_arguments(p)
    p.set_defaults(func=run)
