"""Movella (Xsens) DOT over Bluetooth LE with bleak: discover, connect, set the output rate, start the
real-time stream in the "rate quantities" payload mode (acceleration + angular velocity), follow the
battery, stop cleanly; reconnect when a sensor drops out. Byte layouts: :mod:`.dot_ble`.

``--thigh ADDRESS --shank ADDRESS`` (``kneetrack gateway dot --list`` shows the DOTs in range with
their battery and rate). ``client_factory`` lets the tests put a fake BLE client in bleak's place.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable

from kneetrack.errors import InputError
from kneetrack.gateway.base import Sink, SourceFamily, register, sensor_ids
from kneetrack.gateway.sources import dot_ble as B

DEG = math.pi / 180.0
RECONNECT_S = 1.0


def _bleak_client(address: str, disconnected_callback):
    from bleak import BleakClient

    return BleakClient(address, disconnected_callback=disconnected_callback)


class DotSensor:
    """One DOT: its connection, its stream, its clock."""

    def __init__(self, role: str, address: str, sink: Sink, *, rate_hz: int, mode: B.PayloadMode,
                 client_factory: Callable):
        self.role, self.address, self.sink = role, address, sink
        self.rate_hz, self.mode = rate_hz, mode
        self.client_factory = client_factory
        self.clock = B.TimestampUnwrapper()
        self.n_bad = 0
        self.n_connects = 0

    def _on_measurement(self, _char, data: bytearray) -> None:
        try:
            m = B.decode_measurement(bytes(data), self.mode)
        except B.PayloadError:
            self.n_bad += 1
            return
        if not all(math.isfinite(x) for x in (*m.acc_m_s2, *m.gyr_deg_s)):
            self.n_bad += 1
            return
        self.sink.sample(self.address, self.role, self.clock.seconds(m.timestamp_us), list(m.acc_m_s2),
                         [x * DEG for x in m.gyr_deg_s])

    def _on_battery(self, _char, data: bytearray) -> None:
        try:
            level, _charging = B.decode_battery(bytes(data))
        except B.PayloadError:
            return
        self.sink.info(self.address, battery_pct=float(level))

    async def run(self) -> None:
        """Stream; after a disconnect, connect again (the DOT's clock goes on: no gap is made up)."""
        while True:
            gone = asyncio.Event()
            client = self.client_factory(self.address, lambda _c, gone=gone: gone.set())
            try:
                await self._stream(client, gone)
            except asyncio.CancelledError:
                await self._stop(client)
                raise
            except Exception as exc:  # bleak's errors, a sensor out of range: try again
                if type(exc).__name__ not in ("BleakError", "BleakDeviceNotFoundError") and not isinstance(
                        exc, (OSError, asyncio.TimeoutError, TimeoutError)):
                    raise
            self.sink.info(self.address, connected=False)
            await asyncio.sleep(RECONNECT_S)

    async def _stream(self, client, gone: asyncio.Event) -> None:
        await client.connect()
        self.n_connects += 1
        control = await client.read_gatt_char(B.DEVICE_CONTROL)
        if B.output_rate(control) != self.rate_hz:
            await client.write_gatt_char(B.DEVICE_CONTROL, B.with_output_rate(control, self.rate_hz), response=True)
        self._on_battery(None, await client.read_gatt_char(B.BATTERY))
        await client.start_notify(B.BATTERY, self._on_battery)
        await client.start_notify(self.mode.characteristic, self._on_measurement)
        await client.write_gatt_char(B.MEASUREMENT_CONTROL, B.start_message(self.mode), response=True)
        await gone.wait()

    async def _stop(self, client) -> None:
        """Stop the stream and disconnect (the DOT would otherwise stream on, draining its battery)."""
        try:
            if client.is_connected:
                await client.write_gatt_char(B.MEASUREMENT_CONTROL, B.stop_message(self.mode), response=True)
                await client.stop_notify(self.mode.characteristic)
                await client.stop_notify(B.BATTERY)
                await client.disconnect()
        except Exception:  # already gone
            pass


class DotSource:
    name = "dot"

    def __init__(self, addresses: dict[str, str], *, rate_hz: int = 60, mode: str = "rate_quantities",
                 client_factory: Callable | None = None):
        if rate_hz not in B.RATES_HZ or rate_hz < 10:
            raise InputError(f"--dot-rate must be one of {', '.join(str(r) for r in B.RATES_HZ if r >= 10)} Hz "
                             "(the DOT's output rates; a knee angle needs at least 10 Hz).")
        self.addresses = addresses
        self.rate_hz = rate_hz
        self.mode = B.PAYLOAD_MODES[mode]
        self.client_factory = client_factory or _bleak_client
        self.sensors: dict[str, DotSensor] = {}

    async def run(self, sink: Sink) -> None:
        self.sensors = {role: DotSensor(role, addr, sink, rate_hz=self.rate_hz, mode=self.mode,
                                        client_factory=self.client_factory) for role, addr in self.addresses.items()}
        await asyncio.gather(*(s.run() for s in self.sensors.values()))

    async def list(self, seconds: float) -> list[dict]:
        """The DOTs in range: address, name, signal (dBm), and, connecting to each, battery and rate."""
        from bleak import BleakScanner

        found = await BleakScanner.discover(timeout=seconds, return_adv=True)
        rows = []
        for dev, adv in found.values():
            name = dev.name or adv.local_name or ""
            if "dot" not in name.lower() and B.MEASUREMENT_SERVICE not in (adv.service_uuids or []):
                continue
            row = {"id": dev.address, "role": None, "battery_pct": None, "rssi_dbm": adv.rssi, "rate_hz": None}
            try:
                client = self.client_factory(dev.address, lambda _c: None)
                await client.connect()
                try:
                    row["battery_pct"] = float(B.decode_battery(bytes(await client.read_gatt_char(B.BATTERY)))[0])
                    row["rate_hz"] = B.output_rate(bytes(await client.read_gatt_char(B.DEVICE_CONTROL)))
                finally:
                    await client.disconnect()
            except Exception:  # listed without battery and rate
                pass
            rows.append(row)
        return rows


def _add_arguments(p) -> None:
    g = p.add_argument_group("dot (Movella DOT over Bluetooth LE; --thigh ADDRESS --shank ADDRESS)")
    g.add_argument("--dot-rate", type=int, default=60, help="the DOTs' output rate in Hz (10, 12, 15, 20, 30, 60 "
                   "or 120; default 60)")


def _build(args) -> DotSource:
    ids = sensor_ids(args)
    if not args.list and not ids:
        raise InputError("the dot source needs --thigh ADDRESS --shank ADDRESS (or the four --left-thigh ... "
                         "--right-shank for both knees; kneetrack gateway dot --list shows the DOTs in range).")
    return DotSource(ids or {"thigh": args.thigh, "shank": args.shank}, rate_hz=args.dot_rate)


register(SourceFamily("dot", "Movella DOT over Bluetooth LE (bleak)", _add_arguments, _build))
