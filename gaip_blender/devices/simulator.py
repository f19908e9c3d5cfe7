"""Simulated IMU hardware: a take's motion as real protocol bytes over real pseudo-terminals.

What real hardware does, and so does this:
- each sensor is strapped on with a random mounting rotation R_BS (bone <- sensor);
- orientations are reported in an IMU world frame that is z-up with a random heading, not the
  SMPL model frame (y-up): R_IS = R_GI^T R_MB R_BS^T, so calibration is required;
- the accelerometer reads specific force in the sensor frame, gravity included;
- white noise on orientation and acceleration, int16/decimal quantisation of the protocol;
- optional drop-outs (a sample is not sent) and garbage (random bytes, or a corrupted byte).

Timeline (seconds from start): an optional calibration phase — `hold_s` with the held sensors in
`hold_alignment` (others resting in the T-pose), then `tpose_s` of T-pose — then the motion.
`phases` lists them. Ports: one pty per sensor for WitMotion, one for a hub (GAIP line or HiPNUC
HI221: one binary frame per instant with every node sent then; garbage spoils that frame; the
HiPNUC records are 0x62/0x91 as current gateways send, or with `hipnuc_layout="legacy"` the
slot-indexed 0x61/0x71/0x75 of older firmware, where a dropped node leaves its slot zero). With
`link_dir`, each port is also a stable symlink there (imu0..imu5 or hub0) that unplug()/replug()
remove and re-create, like a udev name of a USB device.

Use in-process: `with Simulator(ori, acc, fps, protocol="gaip") as sim: sim.paths ...`, or
`python -m gaip_blender simulate TAKE`.
"""
import os
import threading
import time
import tty

import numpy as np

from ..calibration import DEFAULT_HELD, HOLD_ALIGNMENTS
from ..rotations import (axis_angle_to_matrix, axis_rotation, matrix_to_axis_angle, matrix_to_quat, quat_to_matrix,
                         slerp)
from ..skeleton import IMU_NAMES
from . import gaip_line, hipnuc, protocols, witmotion
from .sample import STANDARD_GRAVITY, UP

PROTOCOLS = protocols.NAMES


def random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    return quat_to_matrix(q / np.linalg.norm(q, axis=-1, keepdims=True))


def imu_world_to_model(heading):
    """R_GI for a z-up IMU world with the given heading (radians): world z -> model +y."""
    return axis_rotation("Y", heading) @ axis_rotation("X", -np.pi / 2)


class _Port:
    __slots__ = ("master", "slave", "device", "link", "written", "dropped_bytes", "connected")

    def __init__(self, link=None):
        self.link = link
        self.written = self.dropped_bytes = 0
        self.master = self.slave = None
        self.device = None
        self.connected = False

    def open(self):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)          # raw from the start: no echo, no CR/LF mangling
        os.set_blocking(self.master, False)
        self.device = os.ttyname(self.slave)
        if self.link:
            tmp = f"{self.link}.tmp{os.getpid()}"
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(self.device, tmp)
            os.replace(tmp, self.link)
        self.connected = True

    def close(self):
        self.connected = False
        if self.link and os.path.lexists(self.link):
            os.unlink(self.link)
        for fd in (self.master, self.slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = None

    def write(self, data):
        if not self.connected or not data:
            return
        try:
            n = os.write(self.master, data)
        except (BlockingIOError, OSError):
            n = 0                       # nobody reading and the buffer is full: bytes are lost, as on a UART
        self.written += n
        self.dropped_bytes += len(data) - n

    def read_host_bytes(self):
        if not self.connected:
            return b""
        try:
            return os.read(self.master, 4096)
        except (BlockingIOError, OSError):
            return b""

    @property
    def path(self):
        return self.link or self.device


class Simulator:
    def __init__(self, ori, acc, fps=60.0, protocol="witmotion", rate=60.0, drop=0.0, garbage=0.0, seed=None,
                 noise_deg=0.2, acc_noise=0.05, calibration_phase=True, hold_s=3.0, tpose_s=3.0,
                 held=DEFAULT_HELD, hold_alignment="model", shared_heading=True, loop=False, quat_order="wxyz",
                 link_dir=None, sensor_labels=IMU_NAMES, bad_gravity=(), moving_in_hold=(), keep_log=False,
                 valid=None, hipnuc_layout="0x62"):
        if protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {PROTOCOLS}, not {protocol!r}")
        if hipnuc_layout not in hipnuc.LAYOUTS:
            raise ValueError(f"hipnuc_layout must be one of {hipnuc.LAYOUTS}, not {hipnuc_layout!r}")
        self.hipnuc_layout = hipnuc_layout
        ori = np.asarray(ori, dtype=np.float64)
        acc = np.asarray(acc, dtype=np.float64)
        if ori.ndim != 4 or ori.shape[2:] != (3, 3) or acc.shape != ori.shape[:2] + (3,) or len(ori) < 2:
            raise ValueError(f"expected ori (T,S,3,3) and acc (T,S,3) with T >= 2, got {ori.shape}, {acc.shape}")
        self.protocol = protocol
        self.n_sensors = ori.shape[1]
        self.sensor_labels = tuple(sensor_labels)[:self.n_sensors]
        self.fps = float(fps)
        self.rate = float(rate)
        self.drop, self.garbage = float(drop), float(garbage)
        self.noise_deg, self.acc_noise = float(noise_deg), float(acc_noise)
        self.loop = loop
        self.quat_order = quat_order
        self.rng = np.random.default_rng(seed)
        self.held = tuple(held)
        self.hold_alignment = HOLD_ALIGNMENTS[hold_alignment] if isinstance(hold_alignment, str) else np.asarray(
            hold_alignment, dtype=np.float64)
        self.bad_gravity = set(bad_gravity)          # sensors whose accelerometer scale is wrong (x0.5)
        self.moving_in_hold = set(moving_in_hold)    # sensors that rotate during the hold and T-pose
        # hidden truth the calibration must recover
        self.R_BS = random_rotations(self.rng, self.n_sensors)
        headings = self.rng.uniform(-np.pi, np.pi, size=1 if shared_heading else self.n_sensors)
        self.R_GI = np.stack([imu_world_to_model(h) for h in np.broadcast_to(headings, (self.n_sensors,))])
        # samples the source marks invalid are not sent (a drop-out of the original recording)
        self._valid = None if valid is None else np.asarray(valid, bool).reshape(ori.shape[:2])
        self._q_motion = matrix_to_quat(ori)
        self._acc_motion = acc
        calib = (hold_s, tpose_s) if calibration_phase else (0.0, 0.0)
        t_motion = sum(calib)
        self.phases = [("hold", 0.0, calib[0]), ("tpose", calib[0], t_motion),
                       ("motion", t_motion, t_motion + (len(ori) - 1) / self.fps)]
        self.phases = [p for p in self.phases if p[2] > p[1]]
        self.duration = self.phases[-1][2]
        self._hub_clock = float(self.rng.uniform(0, 4000))      # hub uptime at start, seconds
        hub = self.hub = protocols.get(protocol).hub
        n_ports = 1 if hub else self.n_sensors
        names = ["hub0"] if hub else [f"imu{i}" for i in range(n_ports)]
        self.ports = [_Port(os.path.join(link_dir, nm) if link_dir else None) for nm in names]
        self.port_labels = ["hub"] if hub else list(self.sensor_labels)
        self.port_rates = [self.rate] * n_ports
        self.samples_sent = np.zeros(self.n_sensors, np.int64)
        self.samples_dropped = np.zeros(self.n_sensors, np.int64)
        self.garbage_events = 0
        self.host_commands = []       # (port, reg, value) config writes received from the host
        self.log = [] if keep_log else None   # (timeline t, sensor, quat, f_sensor) of every sample sent
        self._prev_r = [None] * self.n_sensors
        self._stop = threading.Event()
        self._thread = None
        self.finished = threading.Event()
        self.started_at = None
        self._lock = threading.Lock()

    # -- ports
    @property
    def paths(self):
        return [p.path for p in self.ports]

    def open(self):
        for p in self.ports:
            p.open()
        return self

    def unplug(self, port):
        with self._lock:
            self.ports[port].close()

    def replug(self, port):
        with self._lock:
            self.ports[port].open()

    def close(self):
        self.stop()
        for p in self.ports:
            p.close()

    # -- what the sensors measure
    def truth_model_frame(self, t):
        """(R_MS (S,3,3) model-frame sensor orientations, a_M (S,3) model-frame free acceleration) at time t."""
        n = self.n_sensors
        phase = next((p for p in self.phases if p[1] <= t < p[2]), self.phases[-1])
        r_tpose = np.swapaxes(self.R_BS, -1, -2)     # bone at rest: R_MS = R_BS^T
        if phase[0] == "motion":
            u = min(max(t - phase[1], 0.0) * self.fps, len(self._q_motion) - 1)
            i = min(int(u), len(self._q_motion) - 2)
            f = u - i
            r_mb = quat_to_matrix(slerp(self._q_motion[i], self._q_motion[i + 1], f))
            a = (1 - f) * self._acc_motion[i] + f * self._acc_motion[i + 1]
            r_ms = r_mb @ r_tpose
        else:
            r_ms = r_tpose.copy()
            if phase[0] == "hold":
                for s in self.held:
                    r_ms[s] = self.hold_alignment
            a = np.zeros((n, 3))
            for s in self.moving_in_hold:
                r_ms[s] = axis_angle_to_matrix(np.array([0.0, 0.6 * np.sin(2.0 * t), 0.0])) @ r_ms[s]
        return r_ms, a

    def source_valid(self, t):
        """(S,) bool: does the source recording have a sample for each sensor at time t."""
        motion = self.phases[-1]
        if self._valid is None or motion[0] != "motion" or t < motion[1]:
            return np.ones(self.n_sensors, bool)
        i = min(int(round((t - motion[1]) * self.fps)), len(self._valid) - 1)
        return self._valid[i]

    def measure(self, t):
        """Raw sensor readings at time t: (quat (S,4) sensor -> IMU world, f_sensor (S,3) m/s^2 with gravity)."""
        r_ms, a_m = self.truth_model_frame(t)
        r_gi_t = np.swapaxes(self.R_GI, -1, -2)
        r_is = r_gi_t @ r_ms
        if self.noise_deg:
            r_is = r_is @ axis_angle_to_matrix(self.rng.normal(scale=np.radians(self.noise_deg), size=(self.n_sensors, 3)))
        a_i = np.einsum("sij,sj->si", r_gi_t, a_m) + STANDARD_GRAVITY * UP
        f = np.einsum("sji,sj->si", r_is, a_i)
        if self.acc_noise:
            f = f + self.rng.normal(scale=self.acc_noise, size=f.shape)
        for s in self.bad_gravity:
            f[s] *= 0.5
        return matrix_to_quat(r_is), f, r_is

    # -- bytes
    def port_sensors(self, port):
        return list(range(self.n_sensors)) if self.hub else [port]

    def frame_bytes(self, t):
        """Per-port bytes for every sensor's sample at time t (drops and garbage applied)."""
        return [self.port_bytes(p, t) for p in range(len(self.ports))]

    def port_bytes(self, port, t):
        quat, f, r_is = self.measure(t)
        present = self.source_valid(t)
        out = b""
        nodes = []          # HiPNUC: every node of this instant goes into one frame
        for s in self.port_sensors(port):
            gyro = np.zeros(3)
            if self._prev_r[s] is not None:
                gyro = np.degrees(matrix_to_axis_angle(self._prev_r[s].T @ r_is[s])) * self.port_rates[port]
            self._prev_r[s] = r_is[s]
            if not present[s] or (self.drop and self.rng.random() < self.drop):
                self.samples_dropped[s] += 1
                continue
            if self.protocol == protocols.WITMOTION:
                data = witmotion.encode_sample(quat[s], f[s], gyro, quat_order=self.quat_order)
            elif self.protocol == protocols.GAIP:
                t_us = int((self._hub_clock + t) * 1e6) & 0xFFFFFFFF
                data = gaip_line.encode_sample(s, t_us, quat[s], f[s])
            else:
                nodes.append((s, quat[s], f[s], gyro))
                data = b""
            if data and self.garbage and self.rng.random() < self.garbage:
                data = self._spoil(data)
            self.samples_sent[s] += 1
            if self.log is not None:
                self.log.append((t, s, quat[s], f[s]))
            out += data
        if nodes:
            t_ms = int((self._hub_clock + t) * 1e3)
            data = hipnuc.encode_nodes(nodes, self.hipnuc_layout, system_time_ms=t_ms, slots=self.n_sensors)
            if self.garbage and self.rng.random() < self.garbage:
                data = self._spoil(data)
            out += data
        return out

    def _spoil(self, data):
        self.garbage_events += 1
        if self.rng.random() < 0.5:
            junk = self.rng.integers(0, 256, size=int(self.rng.integers(1, 33)), dtype=np.uint8).tobytes()
            return junk + data
        b = bytearray(data)
        k = int(self.rng.integers(1, len(b)))
        b[k] ^= int(self.rng.integers(1, 256))
        return bytes(b)

    # -- real time
    def start(self):
        if not self.ports[0].connected:
            self.open()
        self._stop.clear()
        self.finished.clear()
        self._thread = threading.Thread(target=self._run, name=f"sim-{self.protocol}", daemon=True)
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def wait(self, timeout=None):
        return self.finished.wait(timeout)

    def elapsed(self):
        return None if self.started_at is None else time.perf_counter() - self.started_at

    def _run(self):
        """Each port on its own clock: WitMotion sensors are independent devices with their own phase
        (and rate, after a config write); the GAIP hub sends all sensors of an instant together."""
        start = self.started_at = time.perf_counter()
        n_ports = len(self.ports)
        phase = self.rng.uniform(0, 1.0 / self.rate, n_ports) if n_ports > 1 else np.zeros(1)
        t = [float(x) for x in phase]
        wall = [start + x for x in phase]
        done = [False] * n_ports
        while not self._stop.is_set() and not all(done):
            i = min((k for k in range(n_ports) if not done[k]), key=wall.__getitem__)
            delay = wall[i] - time.perf_counter()
            if delay > 0 and self._stop.wait(delay):
                break
            if delay < -0.5:            # we were suspended: skip ahead instead of bursting
                wall[i] = time.perf_counter()
            if t[i] > self.duration:
                if not self.loop:
                    done[i] = True
                    continue
                t[i] -= self.duration
            with self._lock:
                port = self.ports[i]
                port.write(self.port_bytes(i, t[i]))
                self._host_bytes(i, port.read_host_bytes())
            step = 1.0 / self.port_rates[i]
            t[i] += step
            wall[i] += step
        self.finished.set()

    def _host_bytes(self, port, data):
        if not data or self.protocol != protocols.WITMOTION:
            return
        for reg, value in witmotion.parse_config_commands(data):
            self.host_commands.append((port, reg, value))
            if reg == witmotion.REG_RATE:
                hz = {v: k for k, v in witmotion.RATE_CODES.items()}.get(value)
                if hz:
                    self.port_rates[port] = float(hz)

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()
