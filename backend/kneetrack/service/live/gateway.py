"""A sensor gateway in software: replays a :class:`Recording` to an ingest WebSocket
as a phone or laptop bridging the two IMUs would (``kneetrack stream`` uses it).

Packets of ``packet_ms`` of samples are sent when their last sample "has been
measured" (device time / ``rate`` after the start); ``rate=0`` sends as fast as
acks allow. Unacked packets are kept; after a dropped connection the gateway
reconnects, reads ``resume_from_seq`` from the server's ``welcome`` and resends
from there, so nothing is lost or duplicated. Given several URLs (the server processes of a
club's deployment), a connection that fails moves on to the next one.
"""

from __future__ import annotations

import asyncio
import bisect
import json
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from kneetrack.bilateral import BilateralRecording
from kneetrack.errors import KneetrackError
from kneetrack.io.timing import AT_TIME_STAMPS
from kneetrack.recording import Recording
from kneetrack.service.live import protocol as P

_REFUSAL_HINTS = {
    "unknown_session": "Check the session number in the URL: the session's live page in the dashboard shows "
                       "the exact address to stream to.",
}


CLOSE_UNKNOWN_SESSION = 4404  # the server's close code for a session that does not exist (live/routes.py)


class StreamRefused(KneetrackError):
    """The server refused the stream for a reason in the user's hands (a session that does not exist,
    a hello that does not match the stream): retrying would not help, the input needs fixing."""

    def __init__(self, msg: dict):
        self.code = msg.get("code")
        hint = _REFUSAL_HINTS.get(self.code, "")
        super().__init__(f"the server refused the stream: {msg.get('message')}{' ' + hint if hint else ''}")


@dataclass
class StreamReport:
    n_packets: int = 0
    n_samples: int = 0
    packets_sent: int = 0  # including resends
    reconnects: int = 0
    last_acked_seq: int | None = None
    server_n_samples: int | None = None
    first_seq: int | None = None
    time_offset_s: float = 0.0
    gaps: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    elapsed_s: float = 0.0
    send_times: dict = field(default_factory=dict)  # seq -> wall time of the first send (benchmarks)


def _values(rec: Recording) -> list[np.ndarray]:
    return [rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s]


def packetize(rec: Recording | BilateralRecording, packet_ms: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Split a recording into (t_s, (n, 12) values) packets of ``packet_ms`` of samples ((n, 24) for
    both knees: the left leg's 12 values, then the right's)."""
    n_per = max(1, int(round(packet_ms / 1000.0 * rec.sampling_rate_hz)))
    if isinstance(rec, BilateralRecording):
        values = np.column_stack(_values(rec.left) + _values(rec.right))
    else:
        values = np.column_stack(_values(rec))
    return [(rec.t_s[i:i + n_per], values[i:i + n_per]) for i in range(0, len(rec), n_per)]


class Gateway:
    def __init__(self, rec: Recording | BilateralRecording | None, url: str | Sequence[str], *, rate: float = 1.0, packet_ms: float = 20.0,
                 binary: bool = False, max_unacked: int = 500, retries: int = 20,
                 drop_after_packets: int | None = None, on_event: Callable[[dict], None] | None = None,
                 devices: dict | None = None, side: str | None = None, sample_timing: str = AT_TIME_STAMPS,
                 token: str | None = None, sample_rate_hz: float | None = None, gateway_name: str = "kneetrack stream",
                 status: Callable[[], str | None] | None = None, status_interval_s: float = 1.0,
                 once_connected: Callable[[], Awaitable[Any]] | None = None, sensors: Sequence[str] | None = None):
        """``rec`` None: a live feed, whose packets come from :meth:`add_packet` (``sample_rate_hz``
        given) until :meth:`finish`; ``status`` builds the ``status`` message sent after each
        ``welcome`` and every ``status_interval_s`` (``kneetrack gateway``). ``once_connected``: awaited
        once, when the server has welcomed the stream and before the first packet goes (what a coach
        does at the treadmill: press Still once the sensors are connected). A :class:`BilateralRecording`
        (or ``sensors`` = the four of both knees, for a live feed) streams both knees: side ``both``."""
        if rate < 0:
            raise ValueError("rate must be >= 0 (0 = as fast as possible)")
        self.rec = rec
        self.sample_rate_hz = float(rec.sampling_rate_hz if rec is not None else sample_rate_hz)
        self.gateway_name = gateway_name
        self.status = status
        self.status_interval_s = status_interval_s
        self.urls = [url] if isinstance(url, str) else list(url)
        if not self.urls:
            raise ValueError("give at least one ingest URL")
        self._url_index = 0
        self.token = token  # a gateway token (or a coach's log-in token), sent as Authorization: Bearer
        self.rate = rate
        self.binary = binary
        self.max_unacked = max_unacked
        self.retries = retries
        self.drop_after_packets = drop_after_packets
        self.on_event = on_event or (lambda ev: None)
        both = isinstance(rec, BilateralRecording) or (sensors is not None and tuple(sensors) == P.BILATERAL_SENSORS)
        self.sensors = P.BILATERAL_SENSORS if both else P.ONE_LEG_SENSORS
        self.devices = devices or {s: f"replay-{s.replace('_', '-')}" for s in self.sensors}
        self.side = "both" if both else side  # None: let the server use the session's side
        self.sample_timing = sample_timing  # what the values are (kneetrack.io.timing); the server moves interval means
        self.packets = packetize(rec, packet_ms) if rec is not None else []
        # packet i has seq first_seq + _offsets[i]; a live feed leaves numbers out where its sensors
        # delivered nothing (the server reports those as a gap), a recording numbers them 0, 1, 2 ...
        self._offsets: list[int] = list(range(len(self.packets)))
        self._finished = rec is not None
        self._released = 0  # packets before this index are acked and forgotten (live feed)
        self._more = asyncio.Event()
        self.report = StreamReport(n_packets=len(self.packets), n_samples=len(rec) if rec is not None else 0)
        self._acked_index = -1  # highest packet index acked
        self._ack_event = asyncio.Event()
        self._t0_wall: float | None = None
        self._once_connected = once_connected

    def add_packet(self, t_s: np.ndarray, values: np.ndarray, *, skip_before: int = 0) -> None:
        """A live feed's next packet ((n,) t_s, (n, 12) SI values); ``skip_before`` seq numbers are
        left out before it (samples the sensors never delivered: a gap for the session)."""
        offset = (self._offsets[-1] + 1 if self._offsets else 0) + skip_before
        self.packets.append((t_s, values))
        self._offsets.append(offset)
        self.report.n_packets += 1
        self.report.n_samples += len(t_s)
        self._more.set()

    def _release(self) -> None:
        """A live feed forgets the samples of acked packets (the server has them; a resend starts
        after them): hours at the treadmill must not fill the laptop's memory."""
        if self.rec is not None:
            return
        for i in range(self._released, self._acked_index + 1):
            self.packets[i] = None
        self._released = max(self._released, self._acked_index + 1)

    def finish(self) -> None:
        """A live feed has no more packets: send ``bye`` once everything is acked."""
        self._finished = True
        self._more.set()

    @property
    def url(self) -> str:
        """The URL connected to now (the next one in ``urls`` after a failed connection)."""
        return self.urls[self._url_index]

    def _index(self, seq: int | None) -> int:
        """The highest packet index whose seq is <= ``seq`` (-1: none)."""
        if seq is None:
            return -1
        return bisect.bisect_right(self._offsets, seq - self.report.first_seq) - 1

    def _seq(self, i: int) -> int:
        return self.report.first_seq + self._offsets[i]

    @property
    def n_acked_packets(self) -> int:
        return self._acked_index + 1

    def _encode(self, i: int) -> str | bytes:
        t, v = self.packets[i]
        t = t + self.report.time_offset_s
        seq = self._seq(i)
        return P.encode_binary_samples(seq, t, v) if self.binary else P.encode_samples_json(seq, t, v)

    async def run(self) -> StreamReport:
        from websockets.asyncio.client import connect

        start = time.monotonic()
        attempts = 0
        while True:
            try:
                # no permessage-deflate: sensor data hardly compresses and zlib costs both ends CPU
                headers = {"Authorization": f"Bearer {self.token}"} if self.token else None
                async with connect(self.url, max_size=None, open_timeout=10, ping_interval=20,
                                   compression=None, additional_headers=headers) as ws:
                    attempts = 0
                    done = await self._session(ws)
                    if done:
                        break
            except (OSError, asyncio.TimeoutError, ConnectionError) as exc:
                self._fail_or_wait(attempts, exc)
            except Exception as exc:  # websockets.ConnectionClosed and friends
                status = getattr(getattr(exc, "response", None), "status_code", None)
                if status in (401, 403):  # refused credentials: retrying will not help
                    raise ConnectionError(f"the server refused the credentials for {self.url} (HTTP {status}); "
                                          "pass a valid gateway token with --token") from None
                if getattr(getattr(exc, "rcvd", None), "code", None) == CLOSE_UNKNOWN_SESSION:
                    raise StreamRefused({"code": "unknown_session",
                                         "message": f"the session of {self.url} does not exist."}) from None
                if type(exc).__module__.startswith("websockets"):
                    self._fail_or_wait(attempts, exc)
                else:
                    raise
            attempts += 1
            self.report.reconnects += 1
            await asyncio.sleep(min(2.0, 0.1 * 2 ** min(attempts, 5)))
        self.report.elapsed_s = time.monotonic() - start
        return self.report

    def _fail_or_wait(self, attempts: int, exc: Exception) -> None:
        if attempts >= self.retries:
            raise ConnectionError(f"cannot stream to {' or '.join(self.urls)}: {exc}") from None
        self._url_index = (self._url_index + 1) % len(self.urls)  # that server may be down: try the next
        self.on_event({"type": "reconnecting", "reason": str(exc), "url": self.url})

    async def _session(self, ws) -> bool:
        """One connection: hello/welcome, then send from the resume point. True when all acked."""
        from websockets.exceptions import ConnectionClosed

        try:
            await ws.send(P.hello_message(self.sample_rate_hz, self.side, devices=self.devices,
                                          gateway=self.gateway_name, sample_timing=self.sample_timing,
                                          sensors=self.sensors))
        except ConnectionClosed:
            pass  # refused before the hello (an unknown session): the reason is among the messages received
        welcome = await self._read_welcome(ws)
        self._apply_welcome(welcome)
        if self._once_connected is not None:
            once, self._once_connected = self._once_connected, None
            await once()
        i = self._acked_index + 1
        receiver = asyncio.create_task(self._receive(ws))
        status = asyncio.create_task(self._send_status(ws)) if self.status is not None else None
        try:
            sent_here = 0
            while True:
                if i >= len(self.packets):
                    if self._finished:
                        break
                    self._more.clear()
                    await asyncio.wait([receiver, asyncio.create_task(self._more.wait())],
                                       return_when=asyncio.FIRST_COMPLETED, timeout=1.0)
                    if receiver.done():
                        receiver.result()
                        return False
                    continue
                await self._pace(i)
                while i - self._acked_index > self.max_unacked and not receiver.done():
                    self._ack_event.clear()
                    await asyncio.wait([receiver, asyncio.create_task(self._ack_event.wait())],
                                       return_when=asyncio.FIRST_COMPLETED, timeout=1.0)
                if receiver.done():
                    receiver.result()  # raises the connection error
                    return False
                if self.rec is not None:  # (benchmarks; a live feed runs for hours)
                    self.report.send_times.setdefault(self._seq(i), time.time())
                await ws.send(self._encode(i))
                self.report.packets_sent += 1
                sent_here += 1
                i += 1
                if self.drop_after_packets and sent_here >= self.drop_after_packets and (
                        i < len(self.packets) or not self._finished):
                    self.drop_after_packets = None  # drop once, as a flaky network would
                    ws.transport.abort()
                    return False
            await ws.send(json.dumps({"type": "bye"}))
            await asyncio.wait_for(receiver, timeout=30)
            return self._acked_index >= len(self.packets) - 1
        finally:
            receiver.cancel()
            if status is not None:
                status.cancel()

    async def _send_status(self, ws) -> None:
        """The sensors' battery, signal and rate, now and every ``status_interval_s``."""
        while True:
            msg = self.status()
            if msg is not None:
                await ws.send(msg)
            await asyncio.sleep(self.status_interval_s)

    async def _read_welcome(self, ws) -> dict:
        while True:
            msg = json.loads(await asyncio.wait_for(ws.recv(), timeout=10))
            if msg.get("type") == "welcome":
                return msg
            self._handle(msg)
            if msg.get("type") == "error" and msg.get("fatal"):
                raise StreamRefused(msg)

    def _apply_welcome(self, welcome: dict) -> None:
        server_next = welcome.get("resume_from_seq")
        if self.report.first_seq is None:  # a new stream continues the session's numbering
            self.report.first_seq = int(server_next or 0)
            last_t = welcome.get("t_s")
            t0 = self.packets[0][0][0] if self.packets else None
            if last_t is not None and t0 is not None and welcome.get("n_samples", 0) > 0 and t0 <= last_t:
                dt = 1.0 / self.sample_rate_hz
                self.report.time_offset_s = float(last_t + dt - t0)
                self.on_event({"type": "time_offset", "time_offset_s": self.report.time_offset_s})
        self._acked_index = max(self._acked_index, self._index(server_next - 1 if server_next is not None else None))

    async def _pace(self, i: int) -> None:
        if self.rate == 0:
            return
        t_rel = float(self.packets[i][0][-1] - self.packets[0][0][0]) / self.rate
        if self._t0_wall is None:
            self._t0_wall = time.monotonic() - t_rel
        delay = self._t0_wall + t_rel - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)

    async def _receive(self, ws) -> None:
        async for raw in ws:
            if isinstance(raw, bytes):
                continue
            msg = json.loads(raw)
            self._handle(msg)
            if msg.get("type") == "bye":
                return

    def _handle(self, msg: dict) -> None:
        kind = msg.get("type")
        if kind == "ack":
            self._acked_index = max(self._acked_index, self._index(msg["seq"]))
            self._release()
            self.report.last_acked_seq = msg["seq"]
            self.report.server_n_samples = msg.get("n_samples")
            self._ack_event.set()
        elif kind == "bye":
            self.report.last_acked_seq = msg.get("last_seq")
            self.report.server_n_samples = msg.get("n_samples")
            self._acked_index = max(self._acked_index, self._index(msg.get("last_seq")))
        elif kind == "gap":
            self.report.gaps.append(msg)
            self.on_event(msg)
        elif kind == "error":
            self.report.errors.append(msg)
            self.on_event(msg)
        else:
            self.on_event(msg)


async def stream_recording(rec: Recording, url: str, **kw) -> StreamReport:
    return await Gateway(rec, url, **kw).run()
