"""Ports: pyserial URLs (a hub bridged over TCP), discovery, clear errors."""
import socket
import threading
import time

import numpy as np
import pytest

from gaip_mocap.gaip_blender.devices import gaip_line, ports
from gaip_mocap.gaip_blender.devices.rig import FRESH, PortSpec, Rig
from gaip_mocap.gaip_blender.errors import DeviceError


class TcpHub:
    """A GAIP hub behind socket://: accepts one client at a time and streams six sensors at 60 Hz."""

    def __init__(self):
        self.srv = socket.create_server(("127.0.0.1", 0))
        self.port = self.srv.getsockname()[1]
        self.conn = None
        self.stop = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self):
        self.srv.settimeout(0.05)
        k = 0
        while not self.stop.is_set():
            if self.conn is None:
                try:
                    self.conn, _ = self.srv.accept()
                except (socket.timeout, OSError):
                    continue
            data = b"".join(gaip_line.encode_sample(s, k * 16667, [1, 0, 0, 0], [0, 0, 9.81]) for s in range(6))
            try:
                self.conn.sendall(data)
            except OSError:
                self.conn = None
            k += 1
            time.sleep(1 / 60)

    def drop_client(self):
        c, self.conn = self.conn, None
        if c is not None:
            c.close()

    def close(self):
        self.stop.set()
        self.drop_client()
        self.srv.close()


def test_socket_hub_streams_is_lost_when_the_connection_drops_and_reconnects():
    hub = TcpHub()
    rig = Rig([PortSpec(f"socket://127.0.0.1:{hub.port}", "gaip")]).start()
    try:
        # The hub streams fresh frames. One frame can miss a sample's deadline under CPU load (held, then
        # merged into the next), so wait for an all-fresh frame instead of sampling one instant.
        def streaming_fresh():
            f = rig.latest_frame()
            return f is not None and f.index >= 20 and f.state.tolist() == [FRESH] * 6
        end = time.monotonic() + 3
        while not streaming_fresh() and time.monotonic() < end:
            time.sleep(0.005)
        assert streaming_fresh(), rig.latest_frame()
        hub.drop_client()
        # the hub accepts again at once, so "lost" may last only until the next reopen: check the log
        end = time.monotonic() + 3
        while [e[1] for e in rig.events] != ["connected", "lost", "connected"] and time.monotonic() < end:
            time.sleep(0.01)
        assert [e[1] for e in rig.events] == ["connected", "lost", "connected"]
        assert "socket disconnected" in rig.events[1][4]
        n = int(rig.assembler.samples[0])
        time.sleep(0.2)
        assert rig.assembler.samples[0] > n
        st = rig.status()
        assert all(s["state"] == "ok" and s["reconnects"] == 1 for s in st)
    finally:
        rig.stop()
        hub.close()


def test_open_errors_name_the_port(tmp_path):
    with pytest.raises(DeviceError, match="nope"):
        ports.open_port(str(tmp_path / "nope"))
    with pytest.raises(DeviceError, match="unsupported URL scheme"):
        ports.open_port("http://example.invalid/")
    assert not ports.port_present(str(tmp_path / "nope")) and ports.port_present("socket://h:1")


def test_loop_url_and_discovery():
    ser = ports.open_port("loop://")
    ser.write(gaip_line.encode_sample(1, 5, [1, 0, 0, 0], [0, 0, 9.80665]))
    time.sleep(0.05)
    out = gaip_line.GaipLineDecoder().feed(ser.read(ser.in_waiting), 0.0)
    ser.close()
    assert [s.sensor for s in out] == [1] and np.allclose(out[0].acc, 0, atol=1e-3)
    found = ports.list_ports()
    assert all(isinstance(p, ports.PortInfo) and p.device for p in found)
