"""Finding and opening serial ports: local devices (serial.tools.list_ports) and pyserial URLs.

A port is named by a path (/dev/ttyUSB0, COM3, a stable symlink such as /dev/serial/by-id/...) or a
pyserial URL: socket://host:port (a hub bridged over TCP), rfc2217://host:port (a network serial
server), loop:// (loopback, for tests).
"""
import os
from dataclasses import dataclass

import serial
import serial.tools.list_ports

from ..errors import DeviceError
from .protocols import PROTOCOLS

URL_SCHEMES = ("socket://", "rfc2217://", "loop://")
DEFAULT_BAUD = {p.name: p.baud for p in PROTOCOLS.values()}


@dataclass(frozen=True)
class PortInfo:
    device: str
    description: str
    hwid: str
    vid: int = None
    pid: int = None
    serial_number: str = None


def is_url(name):
    return "://" in str(name)


def list_ports():
    """Serial ports this machine has now, sorted by device name."""
    out = [PortInfo(p.device, p.description or "", p.hwid or "", p.vid, p.pid, p.serial_number)
           for p in serial.tools.list_ports.comports()]
    return sorted(out, key=lambda p: p.device)


def port_present(name):
    """False when a local device path does not exist (unplugged); URLs are only known by opening them."""
    return True if is_url(name) else os.path.exists(name)


def open_port(name, baudrate=115200, timeout=0.05):
    """Open a path or URL with pyserial; DeviceError with the reason on failure."""
    name = str(name)
    if is_url(name) and not name.startswith(URL_SCHEMES):
        raise DeviceError(f"{name}: unsupported URL scheme (use one of {', '.join(URL_SCHEMES)})")
    try:
        ser = serial.serial_for_url(name, baudrate=baudrate, timeout=timeout)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise DeviceError(f"{name}: cannot open: {exc}") from None
    try:
        ser.reset_input_buffer()    # bytes queued before we opened are stale
    except (serial.SerialException, OSError, NotImplementedError):
        pass
    return ser
