"""Two x-io NGIMUs on loopback, as their user manual documents them: every measurement is one OSC
bundle whose time tag is the device's own clock, holding a ``/sensors`` message (gyroscope °/s,
accelerometer g, magnetometer µT, barometer hPa: ten float32), and now and then ``/battery``
(%, time to empty min, V, mA) and ``/rssi`` (dBm, %) bundles, sent over UDP to one port per device.

The signals come from the simulator (a 1000 Hz truth, interpolated at each device's true sample
times). Each device has its own clock (``device_s = offset_s + (1 + drift) * true_s``) and samples
at its own nominal rate in that clock; datagrams are lost, reordered and duplicated at the given
probabilities, with a seeded generator. Sending runs in real time in a thread.
"""

from __future__ import annotations

import heapq
import socket
import threading
import time
from dataclasses import dataclass, field

import numpy as np
from pythonosc.osc_bundle_builder import OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

G = 9.80665


@dataclass
class Device:
    port: int
    acc_m_s2: np.ndarray  # (N, 3) truth at t_true_s
    gyr_rad_s: np.ndarray
    rate_hz: float = 100.0
    offset_s: float = 0.0  # device clock at true time 0 (Unix-like seconds)
    drift: float = 0.0  # e.g. 200e-6: the device clock runs 200 ppm fast
    battery_pct: float = 80.0
    rssi_dbm: float = -55.0
    sent: list = field(default_factory=list)  # true times of the /sensors bundles actually sent (once)

    def device_time(self, t_true_s):
        return self.offset_s + (1.0 + self.drift) * np.asarray(t_true_s)


def _bundle(timetag: float, address: str, args: list[float]) -> bytes:
    b = OscBundleBuilder(timetag)
    m = OscMessageBuilder(address)
    for a in args:
        m.add_arg(float(a), "f")
    b.add_content(m.build())
    return b.build().dgram


class NgimuEmulator:
    def __init__(self, t_true_s: np.ndarray, devices: list[Device], *, loss: float = 0.01, reorder: float = 0.01,
                 duplicate: float = 0.005, seed: int = 0, host: str = "127.0.0.1"):
        self.t = np.asarray(t_true_s, float)
        self.devices = devices
        self.loss, self.reorder, self.duplicate = loss, reorder, duplicate
        self.rng = np.random.default_rng(seed)
        self.host = host
        self.wall_start: float | None = None  # time.time() at true time t[0]
        self.n_lost = 0
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def _schedule(self):
        """(true send time, seq, device index, datagram) in time order."""
        events = []
        n = 0
        t0, t1 = self.t[0], self.t[-1]
        for i, dev in enumerate(self.devices):
            d0, d1 = dev.device_time(t0), dev.device_time(t1)
            d = np.arange(np.ceil(d0 * dev.rate_hz), np.floor(d1 * dev.rate_hz)) / dev.rate_hz
            t_true = (d - dev.offset_s) / (1.0 + dev.drift)
            gyr = np.column_stack([np.interp(t_true, self.t, dev.gyr_rad_s[:, j]) for j in range(3)]) * 180 / np.pi
            acc = np.column_stack([np.interp(t_true, self.t, dev.acc_m_s2[:, j]) for j in range(3)]) / G
            for k in range(len(d)):
                args = [*gyr[k], *acc[k], 20.0, -5.0, 40.0, 1013.25]
                events.append((t_true[k], n, i, _bundle(d[k], "/sensors", args), True))
                n += 1
            for tb in np.arange(t0, t1, 1.0):
                dev_t = dev.device_time(tb)
                pct = dev.battery_pct - 0.01 * (tb - t0)
                events.append((tb, n, i, _bundle(dev_t, "/battery", [pct, 300.0, 3.9, -120.0]), False))
                events.append((tb + 0.5, n + 1, i, _bundle(dev_t + 0.5, "/rssi", [dev.rssi_dbm, 90.0]), False))
                n += 2
        heapq.heapify(events)
        return [heapq.heappop(events) for _ in range(len(events))]

    def start(self) -> NgimuEmulator:
        events = self._schedule()
        self._thread = threading.Thread(target=self._run, args=(events,), daemon=True)
        self._thread.start()
        return self

    def _run(self, events) -> None:
        socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in self.devices]  # one per device
        try:
            self.wall_start = time.time() + 0.05
            mono_start = time.monotonic() + 0.05
            held = None  # a datagram held back to arrive after the next one (reordering)
            for t_true, _, i, dgram, is_sample in events:
                if self._stop.is_set():
                    return
                delay = mono_start + (t_true - self.t[0]) - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                dev = self.devices[i]
                if is_sample and self.rng.random() < self.loss:
                    self.n_lost += 1
                    continue
                if is_sample:
                    dev.sent.append(t_true)
                addr = (self.host, dev.port)
                sock = socks[i]
                if held is None and is_sample and self.rng.random() < self.reorder:
                    held = (dgram, addr, i)
                    continue
                sock.sendto(dgram, addr)
                if is_sample and self.rng.random() < self.duplicate:
                    sock.sendto(dgram, addr)
                if held is not None:
                    socks[held[2]].sendto(held[0], held[1])
                    held = None
            if held is not None:
                socks[held[2]].sendto(held[0], held[1])
        finally:
            for sock in socks:
                sock.close()

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)
