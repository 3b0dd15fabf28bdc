"""``kneetrack gateway``'s asyncio glue: a source feeds the :class:`~.aligner.Aligner`, whose packets
go to the live session through :class:`kneetrack.service.live.gateway.Gateway` — the client of
``kneetrack stream`` (hello, binary frames, acks, reconnect, resume from ``resume_from_seq``, several
``--url``). Packets are kept until acked however long the server or the Wi-Fi is away."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from kneetrack.gateway.aligner import BILATERAL_ROLES, ROLES, Aligner
from kneetrack.gateway.base import Source
from kneetrack.gateway.status import SensorStatus, status_message

TICK_S = 0.01
SIGNAL_WINDOW_S = 5.0


class _Clock:
    """Wall-clock seconds (Unix time) that never jump: monotonic time plus the offset at start."""

    def __init__(self):
        self._offset = time.time() - time.monotonic()

    def __call__(self) -> float:
        return time.monotonic() + self._offset


@dataclass
class GatewayOptions:
    urls: list[str] = field(default_factory=list)
    token: str | None = None
    thigh_id: str | None = None  # None: the source's own assignment (NGIMU: the port)
    shank_id: str | None = None
    rate_hz: float | None = None
    side: str | None = None
    retries: int = 10**9
    sample_timing: str = "at_time_stamps"
    duration_s: float | None = None  # stop by itself after this long (tests, unattended runs)
    sensor_ids: dict[str, str] = field(default_factory=dict)  # role -> id; the four roles: both knees

    @property
    def roles(self) -> tuple[str, ...]:
        return BILATERAL_ROLES if set(self.sensor_ids) == set(BILATERAL_ROLES) else ROLES

    def wanted(self, role: str) -> str | None:
        """The id the command line gave the ``role`` sensor (None: the source's own assignment)."""
        if role in self.sensor_ids:
            return self.sensor_ids[role]
        return {"thigh": self.thigh_id, "shank": self.shank_id}.get(role)


class Runner:
    """The :class:`~.base.Sink` of a source; see the module docstring."""

    def __init__(self, options: GatewayOptions, *, on_event: Callable[[dict], None] | None = None):
        self.options = options
        self.on_event = on_event or (lambda ev: None)
        self.now = _Clock()
        self.roles = options.roles
        self.aligner = Aligner(rate_hz=options.rate_hz, roles=self.roles)
        self.status: dict[str, SensorStatus] = {}  # by sensor id
        self.role_of: dict[str, str] = {}  # sensor id -> role
        self.gateway = None
        self._stop = asyncio.Event()

    # ------------------------------------------------------------------ Sink
    def _role(self, sensor_id: str, role: str | None) -> str | None:
        """The --thigh/--shank ids decide; a sensor they do not name keeps the role its source gave
        (an NGIMU's by the port it sends to), if any."""
        named = {self.options.wanted(r): r for r in self.roles}.get(sensor_id)
        role = named or role
        if role is not None:
            self.role_of.setdefault(sensor_id, role)
        return role

    def _status(self, sensor_id: str) -> SensorStatus:
        return self.status.setdefault(sensor_id, SensorStatus(sensor_id=sensor_id))

    def sample(self, sensor_id, role, device_s, acc_m_s2, gyr_rad_s) -> None:
        arrival = self.now()
        st = self._status(sensor_id)
        st.note_sample(arrival, float(device_s), SIGNAL_WINDOW_S)
        role = self._role(sensor_id, role)
        if role not in self.roles:
            return
        self.aligner.add(role, float(device_s), acc_m_s2, gyr_rad_s, arrival)
        st.rate_hz = self.aligner.sensors[role].stats.rate_hz

    def info(self, sensor_id, *, battery_pct=None, rssi_dbm=None, connected=None) -> None:
        st = self._status(sensor_id)
        if battery_pct is not None:
            st.battery_pct = battery_pct
        if rssi_dbm is not None:
            st.rssi_dbm = rssi_dbm
        if connected is False:
            st.last_arrival_s = None

    # ------------------------------------------------------------------ status
    def sensors_status(self) -> dict[str, dict]:
        now = self.now()
        out = {}
        for role in self.roles:
            ids = [i for i, r in self.role_of.items() if r == role]
            want = self.options.wanted(role)
            sid = ids[-1] if ids else want
            st = self.status.get(sid) if sid is not None else None
            dt = self.aligner.sensors[role].dt_s
            out[role] = (st.to_dict(now, dt) if st is not None else
                         {"id": sid, "connected": False, "battery_pct": None, "signal_pct": None,
                          "rssi_dbm": None, "rate_hz": None})
        return out

    def status_message(self) -> str:
        return status_message(self.sensors_status())

    # ------------------------------------------------------------------ run
    def stop(self) -> None:
        self._stop.set()

    async def run(self, source: Source):
        """Stream until :meth:`stop` (or ``duration_s``); then send what is left, wait for its acks,
        say ``bye``. -> the Gateway's StreamReport (None if the sensors never both delivered)."""
        from kneetrack.service.live.gateway import Gateway

        src = asyncio.create_task(source.run(self))
        started = time.monotonic()
        gw_task = None
        try:
            while not self._stop.is_set():
                if src.done():
                    src.result()  # a source that fails (a port in use) stops the gateway
                    break
                if self.options.duration_s is not None and time.monotonic() - started >= self.options.duration_s:
                    break
                for pkt in self.aligner.tick(self.now()):
                    if self.gateway is None:
                        self.gateway = Gateway(
                            None, self.options.urls, rate=0, binary=True, retries=self.options.retries,
                            on_event=self.on_event, side=self.options.side, token=self.options.token,
                            sample_rate_hz=self.aligner.rate_hz, gateway_name="kneetrack gateway",
                            devices=self._devices(), status=self.status_message,
                            sample_timing=self.options.sample_timing, max_unacked=1500, sensors=self.roles)
                        gw_task = asyncio.create_task(self.gateway.run())
                        self.on_event({"type": "started", "rate_hz": self.aligner.rate_hz})
                    self.gateway.add_packet(pkt.t_s, pkt.values, skip_before=pkt.skip_before)
                if gw_task is not None and gw_task.done():
                    gw_task.result()  # refused credentials and the like
                    break
                try:
                    await asyncio.wait_for(self._stop.wait(), TICK_S)
                except (asyncio.TimeoutError, TimeoutError):
                    pass
        finally:
            src.cancel()
            await asyncio.gather(src, return_exceptions=True)
        for pkt in self.aligner.finish():  # what the sensors delivered until the stop goes too
            if self.gateway is not None:
                self.gateway.add_packet(pkt.t_s, pkt.values, skip_before=pkt.skip_before)
        if self.gateway is None:
            return None
        self.gateway.finish()
        return await gw_task

    def _devices(self) -> dict:
        return {role: str(sid) for role, sid in ((r, self.sensors_status()[r]["id"]) for r in self.roles) if sid}


async def list_sensors(source: Source, seconds: float) -> list[dict]:
    """The sensors ``source`` hears within ``seconds``: id, role (if the source knows it), battery, rate."""
    runner = Runner(GatewayOptions())
    task = asyncio.create_task(source.run(runner))
    try:
        await asyncio.wait_for(asyncio.shield(task), seconds)
    except (asyncio.TimeoutError, TimeoutError):
        pass
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
    if task.done() and not task.cancelled() and task.exception() is not None:
        raise task.exception()
    now = runner.now()
    rows = []
    for sid, st in runner.status.items():
        d = st.to_dict(now, None)
        ds = sorted(dev for _, dev in st.recent)
        rate = (len(ds) - 1) / (ds[-1] - ds[0]) if len(ds) > 2 and ds[-1] > ds[0] else None
        rows.append({"id": sid, "role": runner.role_of.get(sid), "battery_pct": d["battery_pct"],
                     "rssi_dbm": d["rssi_dbm"], "rate_hz": None if rate is None else round(rate, 1)})
    return rows
