"""A generic line stream, for home-made sensors (an ESP32 + IMU): UDP or a serial port (pyserial).

One CSV line per sample per sensor::

    ID,T_S,AX,AY,AZ,GX,GY,GZ[,BATTERY_PCT]

``ID`` the sensor's name (no comma), ``T_S`` its device time in s (its own clock, any origin),
acceleration in m/s^2 (or ``--acc-unit g``), angular rate in rad/s (or ``--gyr-unit deg/s``), and
optionally its battery level in %. Lines starting with ``#`` and empty lines are skipped; a line that
does not parse is counted and skipped. Over UDP a datagram may hold several lines. Roles come from
``--thigh ID --shank ID`` (or, both knees, ``--left-thigh ID --left-shank ID --right-thigh ID --right-shank ID``).
"""

from __future__ import annotations

import asyncio
import math

from kneetrack.errors import InputError
from kneetrack.gateway.base import Sink, SourceFamily, register, sensor_ids
from kneetrack.units import acc_scale, gyr_scale


class LineParser:
    """Text lines -> sink calls (no I/O)."""

    def __init__(self, sink: Sink, *, acc_unit: str = "m/s2", gyr_unit: str = "rad/s"):
        self.sink = sink
        self.acc = acc_scale(acc_unit)
        self.gyr = gyr_scale(gyr_unit)
        self.n_bad = 0

    def feed_text(self, text: str) -> None:
        for line in text.splitlines():
            self.line(line)

    def line(self, line: str) -> None:
        line = line.strip()
        if not line or line.startswith("#"):
            return
        parts = line.split(",")
        if len(parts) not in (8, 9):
            self.n_bad += 1
            return
        try:
            nums = [float(x) for x in parts[1:]]
        except ValueError:
            self.n_bad += 1
            return
        if not all(math.isfinite(x) for x in nums[:7]):
            self.n_bad += 1
            return
        sid = parts[0].strip()
        t, acc, gyr = nums[0], [x * self.acc for x in nums[1:4]], [x * self.gyr for x in nums[4:7]]
        self.sink.sample(sid, None, t, acc, gyr)
        if len(nums) == 8 and math.isfinite(nums[7]):
            self.sink.info(sid, battery_pct=nums[7])


class _Udp(asyncio.DatagramProtocol):
    def __init__(self, parser: LineParser):
        self.parser = parser

    def datagram_received(self, data: bytes, addr) -> None:
        self.parser.feed_text(data.decode("utf-8", "replace"))


class LineSource:
    name = "line"

    def __init__(self, *, udp_port: int | None, serial: str | None, baud: int = 115200, host: str = "0.0.0.0",
                 acc_unit: str = "m/s2", gyr_unit: str = "rad/s"):
        if (udp_port is None) == (serial is None):
            raise InputError("the line source needs --udp-port PORT or --serial DEVICE (one of them).")
        self.udp_port, self.serial, self.baud, self.host = udp_port, serial, baud, host
        self.acc_unit, self.gyr_unit = acc_unit, gyr_unit

    async def run(self, sink: Sink) -> None:
        parser = LineParser(sink, acc_unit=self.acc_unit, gyr_unit=self.gyr_unit)
        if self.udp_port is not None:
            await self._udp(parser)
        else:
            await self._serial(parser)

    async def _udp(self, parser: LineParser) -> None:
        loop = asyncio.get_running_loop()
        try:
            tr, _ = await loop.create_datagram_endpoint(lambda: _Udp(parser), local_addr=(self.host, self.udp_port))
        except OSError as exc:
            raise InputError(f"cannot listen on UDP port {self.udp_port} ({exc.strerror}); pick another port.") from None
        try:
            await asyncio.Event().wait()
        finally:
            tr.close()

    async def _serial(self, parser: LineParser) -> None:
        import serial  # pyserial

        try:
            port = serial.Serial(self.serial, self.baud, timeout=0.05)
        except (serial.SerialException, OSError) as exc:
            raise InputError(f"cannot open the serial port {self.serial} ({exc}); check the device name "
                             "and that no other program holds it.") from None
        loop = asyncio.get_running_loop()
        stop = False

        def reader():  # a thread: pyserial blocks; each whole line goes to the loop
            buf = b""
            while not stop:
                chunk = port.read(4096)
                if not chunk:
                    continue
                buf += chunk
                *lines, buf = buf.split(b"\n")
                if lines:
                    text = b"\n".join(lines).decode("utf-8", "replace")
                    loop.call_soon_threadsafe(parser.feed_text, text)

        try:
            await asyncio.to_thread(reader)
        finally:
            stop = True
            port.close()


def _add_arguments(p) -> None:
    g = p.add_argument_group("line (CSV lines ID,T_S,AX,AY,AZ,GX,GY,GZ[,BATTERY_PCT] over UDP or a serial port)")
    g.add_argument("--udp-port", type=int, default=None, help="UDP port the sensors send their lines to")
    g.add_argument("--serial", default=None, metavar="DEVICE", help="serial port, e.g. /dev/ttyUSB0 or COM3")
    g.add_argument("--baud", type=int, default=115200, help="serial baud rate (default 115200)")
    g.add_argument("--acc-unit", choices=("m/s2", "g"), default="m/s2", help="the lines' acceleration unit")
    g.add_argument("--gyr-unit", choices=("rad/s", "deg/s"), default="rad/s", help="the lines' angular-rate unit")


def _build(args) -> LineSource:
    if not args.list and not sensor_ids(args):
        raise InputError("the line source needs --thigh ID --shank ID (or the four --left-thigh ... --right-shank "
                         "for both knees): the sensor names at the start of their lines (kneetrack gateway line "
                         "--udp-port N --list shows them).")
    return LineSource(udp_port=args.udp_port, serial=args.serial, baud=args.baud, host=args.listen,
                      acc_unit=args.acc_unit, gyr_unit=args.gyr_unit)


register(SourceFamily("line", "CSV lines over UDP or a serial port (home-made sensors)", _add_arguments, _build))
