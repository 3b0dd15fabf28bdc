"""x-io NGIMU over Wi-Fi/UDP: OSC bundles, decoded with python-osc.

As the NGIMU user manual documents its messages (each sent inside a bundle whose OSC time tag is the
device's time of the measurement):

* ``/sensors``: gyroscope x, y, z (°/s), accelerometer x, y, z (g), magnetometer x, y, z (µT),
  barometer (hPa) — ten float32. The gateway uses the first six.
* ``/battery``: battery level (%), time to empty (min), voltage (V), current (mA)[, charger state].
* ``/rssi``: the Wi-Fi signal strength (dBm)[, %], when the device sends it.

Each NGIMU is set (in its settings) to send to this computer on its own UDP port: one port for the
thigh sensor, one for the shank (``--thigh-port 8001 --shank-port 8002``). A sensor's id is
``ngimu-PORT@ADDRESS`` (the port it sends to, the address it sends from). Messages other than these are ignored (an NGIMU sends many: /quaternion,
/euler, /temperature, ...); datagrams that are not OSC are counted and dropped.
"""

from __future__ import annotations

import asyncio
import math

from pythonosc import osc_bundle, osc_message
from pythonosc.parsing import osc_types

from kneetrack.errors import InputError
from kneetrack.gateway.base import Sink, SourceFamily, register, sensor_ids
from kneetrack.units import STANDARD_GRAVITY_M_S2

DEG = math.pi / 180.0
_NTP_IMMEDIATELY = osc_types.IMMEDIATELY


def decode_datagram(dgram: bytes) -> list[tuple[float | None, str, list]]:
    """-> [(device time in s since 1970 or None (no time tag), address, arguments)], bundles unpacked
    (nested ones too). Raises ValueError for a datagram that is not OSC."""
    if osc_bundle.OscBundle.dgram_is_bundle(dgram):
        try:
            return _walk(osc_bundle.OscBundle(dgram))
        except osc_bundle.ParseError as exc:
            raise ValueError(f"not an OSC bundle: {exc}") from None
    if osc_message.OscMessage.dgram_is_message(dgram):
        try:
            msg = osc_message.OscMessage(dgram)
        except osc_message.ParseError as exc:
            raise ValueError(f"not an OSC message: {exc}") from None
        return [(None, msg.address, list(msg.params))]
    raise ValueError("not an OSC packet")


def _walk(bundle: osc_bundle.OscBundle) -> list[tuple[float | None, str, list]]:
    t = None if bundle.timestamp == _NTP_IMMEDIATELY else float(bundle.timestamp)
    out = []
    for content in bundle:
        if isinstance(content, osc_message.OscMessage):
            out.append((t, content.address, list(content.params)))
        else:
            out.extend(_walk(content))
    return out


def _numbers(args: list) -> list[float]:
    return [float(a) for a in args if isinstance(a, (int, float)) and not isinstance(a, bool)]


class NgimuProtocol(asyncio.DatagramProtocol):
    def __init__(self, role: str, port: int, sink: Sink):
        self.role = role
        self.port = port
        self.sink = sink
        self.n_bad = 0

    def datagram_received(self, data: bytes, addr) -> None:
        sensor_id = f"ngimu-{self.port}@{addr[0]}"  # the port it sends to, from where
        try:
            messages = decode_datagram(data)
        except ValueError:
            self.n_bad += 1
            return
        for t, address, args in messages:
            self.handle(sensor_id, t, address, args)

    def handle(self, sensor_id: str, t: float | None, address: str, args: list) -> None:
        nums = _numbers(args)
        if address == "/sensors":
            if len(nums) < 6 or not all(math.isfinite(x) for x in nums[:6]):
                self.n_bad += 1
                return
            gyr = [x * DEG for x in nums[0:3]]
            acc = [x * STANDARD_GRAVITY_M_S2 for x in nums[3:6]]
            self.sink.sample(sensor_id, self.role, self.sink.now() if t is None else t, acc, gyr)
        elif address == "/battery" and nums:
            self.sink.info(sensor_id, battery_pct=nums[0])
        elif address == "/rssi" and nums:
            dbm = next((x for x in nums if x < 0), None)
            if dbm is not None:
                self.sink.info(sensor_id, rssi_dbm=dbm)


class NgimuSource:
    name = "ngimu"

    def __init__(self, ports: dict[str, int], host: str = "0.0.0.0"):
        if len(set(ports.values())) != len(ports):
            raise InputError("--thigh-port and --shank-port must differ: each NGIMU sends to its own port.")
        self.ports = ports
        self.host = host
        self.protocols: dict[str, NgimuProtocol] = {}

    async def run(self, sink: Sink) -> None:
        loop = asyncio.get_running_loop()
        transports = []
        try:
            for role, port in self.ports.items():
                try:
                    tr, proto = await loop.create_datagram_endpoint(
                        lambda role=role, port=port: NgimuProtocol(role, port, sink), local_addr=(self.host, port))
                except OSError as exc:
                    raise InputError(f"cannot listen on UDP port {port} for the {role} NGIMU ({exc.strerror}); "
                                     "another program uses it, or pick another port.") from None
                transports.append(tr)
                self.protocols[role] = proto
            await asyncio.Event().wait()  # until cancelled
        finally:
            for tr in transports:
                tr.close()


def _add_arguments(p) -> None:
    g = p.add_argument_group("ngimu (x-io NGIMU over Wi-Fi/UDP)")
    g.add_argument("--thigh-port", type=int, default=8001, help="UDP port the thigh NGIMU sends to (default 8001)")
    g.add_argument("--shank-port", type=int, default=8002, help="UDP port the shank NGIMU sends to (default 8002)")
    g.add_argument("--listen", default="0.0.0.0", help="address to receive on (default all: the sensors come "
                   "over Wi-Fi; 127.0.0.1 for an emulator on this computer)")


def _build(args) -> NgimuSource:
    if len(sensor_ids(args)) == 4:
        raise InputError("the ngimu source streams one leg (a port for the thigh, one for the shank); for both "
                         "knees use the dot or line source with --left-thigh ... --right-shank.")
    return NgimuSource({"thigh": args.thigh_port, "shank": args.shank_port}, host=args.listen)


register(SourceFamily("ngimu", "x-io NGIMU over Wi-Fi (OSC over UDP, one port per sensor)", _add_arguments, _build))
