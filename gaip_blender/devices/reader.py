"""One reader thread per port: read bytes, stamp their arrival, decode, hand samples on.

The thread never waits on anyone: samples go to a `sink` callable that must not block (the rig's
appends to a deque). A read error or vanished device (unplugged USB, closed pty, dropped socket)
closes the port and reports `lost`; the thread then tries to reopen the same name every
`reopen_interval` seconds and reports `connected` when it succeeds. A port that is open but silent
for `silence_reopen_s` is closed and reopened too (USB adapters can wedge).
"""
import threading
import time

import serial

from ..errors import DeviceError
from .gaip_line import GaipLineDecoder
from .hipnuc import HipnucDecoder
from . import protocols
from .ports import DEFAULT_BAUD, open_port
from .sample import Sample
from .witmotion import WitMotionDecoder

DECODERS = {protocols.WITMOTION: WitMotionDecoder, protocols.GAIP: GaipLineDecoder, protocols.HIPNUC: HipnucDecoder}
assert set(DECODERS) == set(protocols.NAMES), "every protocol of the registry needs a decoder"


class PortReader:
    def __init__(self, name, protocol, sink, sensor_map, baudrate=None, on_event=None, reopen_interval=0.2,
                 silence_reopen_s=3.0, clock=time.perf_counter):
        if protocol not in DECODERS:
            raise ValueError(f"unknown protocol {protocol!r}; use one of {sorted(DECODERS)}")
        self.name = str(name)
        self.protocol = protocol
        self.decoder = DECODERS[protocol]()
        self.sensor_map = dict(sensor_map)      # protocol sensor id -> rig slot
        self.baudrate = baudrate or DEFAULT_BAUD[protocol]
        self._sink = sink
        self._on_event = on_event or (lambda kind, reader, message: None)
        self.reopen_interval = reopen_interval
        self.silence_reopen_s = silence_reopen_s
        self.clock = clock
        self.connected = False
        self.opens = 0
        self.losses = 0
        self.bytes_read = 0
        self.unmapped = 0
        self.last_error = ""
        self.last_bytes_at = None
        self._ser = None
        self._stop = threading.Event()
        self._thread = None

    def start(self):
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"gaip-reader {self.name}", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout=1.0):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        self._close()

    def write(self, data):
        """Send bytes to the device (e.g. WitMotion config commands); False when not connected."""
        ser = self._ser
        if ser is None:
            return False
        try:
            ser.write(data)
            return True
        except (serial.SerialException, OSError):
            return False

    def _close(self):
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except (serial.SerialException, OSError):
                pass

    def _lost(self, why):
        self._close()
        if self.connected:
            self.connected = False
            self.losses += 1
            self.last_error = why
            self._on_event("lost", self, why)

    def _run(self):
        while not self._stop.is_set():
            if self._ser is None:
                try:
                    self._ser = open_port(self.name, self.baudrate)
                except DeviceError as exc:
                    self.last_error = str(exc)
                    self._stop.wait(self.reopen_interval)
                    continue
                self.decoder.reset()
                self.opens += 1
                self.connected = True
                self.last_bytes_at = self.clock()
                self._on_event("connected", self, "")
            try:
                data = self._ser.read(self._ser.in_waiting or 1)
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                # TypeError/AttributeError: pyserial internals after the fd vanished under it
                self._lost(f"read failed: {exc}")
                continue
            now = self.clock()
            if not data:
                if now - self.last_bytes_at > self.silence_reopen_s:
                    self._lost(f"no data for {self.silence_reopen_s:.0f} s")
                continue
            self.last_bytes_at = now
            self.bytes_read += len(data)
            samples = self.decoder.feed(data, now)
            if samples:
                out = []
                for s in samples:
                    slot = self.sensor_map.get(s.sensor)
                    if slot is None:
                        self.unmapped += 1
                    else:
                        out.append(Sample(slot, s.t_arrival, s.quat, s.acc, s.t_device))
                if out:
                    self._sink(out)
        self._close()
