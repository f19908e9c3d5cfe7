"""Soak: a long simulated live session (six sensors at 60 Hz over pseudo-terminals, drop-outs, garbage
bursts) received by the real pipeline (PortReader threads -> Rig -> TakeWriter), with a loss ledger.

  python -m gaip_blender soak [--minutes 30] [--speed 10] [--protocol gaip|witmotion|hipnuc] [--model M.onnx]
  python -m gaip_blender soak --batch-bake 200 [--frames 300] [--model M.onnx] [--drop-actions]
                                 (batch-bake soak instead: devtools/soak_batch.py)

--minutes is session time; --speed compresses it (the simulator sends, and the rig assembles, at
60 x speed Hz, so 30 session minutes take 30 / speed real minutes). The simulator runs in a child
process (its CPU is not counted) and, besides a random per-sample drop and garbage probability, every
120 session-seconds unplugs a port for 2 s (the hub: all six sensors; WitMotion: one sensor, in
turn) and every 90 session-seconds sends a 1 s garbage burst (30 % of samples spoiled).

Ledger (samples): sent = reached a connected port, minus those the simulator's own drop skipped.
Explained losses: samples whose bytes were corrupted (checksum/format rejects), samples unread in a pty
when it was unplugged (queue length read with FIONREAD), bytes queued on a new pty before the reader
reopened it (open_port discards those as stale; counted by a wrapper), bytes the pty could not take,
and one partial sample per reconnect. unexplained = sent - received - explained (target 0).
Frames: emitted by the rig, recorded by the TakeWriter (target: equal), the take re-read at the end.
Memory: RSS sampled each second; growth = end - after warm-up (first 10 % or 2 session-minutes),
and its slope. CPU: this process (readers, assembler, writer, optional engine) in % of one core.
"""
import json
import math
import multiprocessing as mp
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.devices.protocols import NAMES as PROTOCOLS
from gaip_mocap.gaip_blender.errors import InputError

UNPLUG_EVERY_S, UNPLUG_FOR_S = 120.0, 2.0
BURST_EVERY_S, BURST_FOR_S, BURST_GARBAGE = 90.0, 1.0, 0.3


def add_arguments(parser):
    parser.add_argument("--minutes", type=float, default=30.0, help="session length in minutes (default 30)")
    parser.add_argument("--speed", type=float, default=10.0, help="time compression (default 10)")
    parser.add_argument("--protocol", choices=PROTOCOLS, default="gaip")
    parser.add_argument("--drop", type=float, default=0.005, help="per-sample drop probability (default 0.005)")
    parser.add_argument("--garbage", type=float, default=0.002, help="per-sample garbage probability")
    parser.add_argument("--model", type=Path, default=None, help="also push every frame into the engine's stream")
    parser.add_argument("--out", type=Path, default=None, help="keep the recorded take here (default: deleted)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="also print the figures as one JSON line")
    parser.add_argument("--batch-bake", type=int, default=0, metavar="N",
                        help="instead: bake N generated takes in one headless Blender session (needs bpy)")
    parser.add_argument("--frames", type=int, default=300, help="frames per generated take (--batch-bake)")
    parser.add_argument("--drop-actions", action="store_true",
                        help="--batch-bake control run: remove each Action after baking it")


def synthetic_motion(seconds, fps=60.0, seed=0):
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix

    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * fps))[:, None, None] / fps
    amp, freq, phase = rng.normal(size=(1, 6, 3)), rng.uniform(0.2, 1.5, (1, 6, 3)), rng.uniform(0, 6.3, (1, 6, 3))
    return axis_angle_to_matrix(amp * np.sin(2 * np.pi * freq * t + phase)), 3 * np.cos(2 * np.pi * freq * t + phase)


# ------------------------------------------------------------------ simulator (child process)
def _simulator_main(conn, cfg):
    import fcntl
    import struct
    import termios

    from gaip_mocap.gaip_blender.devices.simulator import Simulator, _Port

    class CountingPort(_Port):
        """Counts writes the pty could not take whole: each cuts a sample and spoils the next one."""
        __slots__ = ("overflows",)

        def __init__(self, link=None):
            super().__init__(link)
            self.overflows = 0

        def write(self, data):
            before = self.dropped_bytes
            super().write(data)
            if self.dropped_bytes > before:
                self.overflows += 1

    class CountingSimulator(Simulator):
        """Counts what the plain simulator cannot tell: samples generated while a port is unplugged,
        garbage that corrupted a sample (versus junk prepended to an intact one), bytes left unread."""

        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            self.ports = [CountingPort(p.link) for p in self.ports]
            self.unplugged_samples = 0
            self.corrupted = 0
            self.unread_at_unplug = 0

        def port_bytes(self, port, t):
            before = int(self.samples_sent.sum())
            data = super().port_bytes(port, t)
            if not self.ports[port].connected:
                self.unplugged_samples += int(self.samples_sent.sum()) - before
            return data

        def _spoil(self, data):
            out = super()._spoil(data)
            if len(out) == len(data):
                k = next(i for i in range(len(data)) if data[i] != out[i])
                # a WitMotion sample is 0x51 acc, 0x52 gyro, [0x53 angles], 0x59 quat frames of 11 bytes:
                # a corrupted gyro or angle frame costs nothing, the acc or quat frame costs the sample
                if self.protocol == "hipnuc":      # one CRC'd frame carries every node: all are lost
                    self.corrupted += data[7] if len(data) > 7 else 1
                elif self.protocol != "witmotion" or k < 11 or k >= len(data) - 11:
                    self.corrupted += 1
            return out

        def unplug(self, port):
            with self._lock:
                p = self.ports[port]
                buf = fcntl.ioctl(p.slave, termios.FIONREAD, struct.pack("i", 0))
                self.unread_at_unplug += struct.unpack("i", buf)[0]
                p.close()

    speed = cfg["speed"]
    ori, acc = synthetic_motion(60.0, seed=cfg["seed"])
    sim = CountingSimulator(ori, acc, fps=60.0 * speed, protocol=cfg["protocol"], rate=60.0 * speed,
                            drop=cfg["drop"], garbage=cfg["garbage"], seed=cfg["seed"], calibration_phase=False,
                            loop=True, link_dir=cfg["link_dir"], noise_deg=0.2, acc_noise=0.05)
    sim.open()
    conn.send({"paths": sim.paths, "protocol": cfg["protocol"]})
    conn.recv()  # the receiver is listening
    sim.start()
    t0 = time.perf_counter()
    session = cfg["minutes"] * 60.0
    unplugs, bursts, next_unplug, next_burst, k = 0, 0, UNPLUG_EVERY_S, BURST_EVERY_S, 0
    while True:
        s = (time.perf_counter() - t0) * speed
        if s >= session:
            break
        if s >= next_unplug:
            port = k % len(sim.ports)
            sim.unplug(port)
            time.sleep(UNPLUG_FOR_S / speed)
            sim.replug(port)
            unplugs, k, next_unplug = unplugs + 1, k + 1, next_unplug + UNPLUG_EVERY_S
        elif s >= next_burst:
            sim.garbage = BURST_GARBAGE
            time.sleep(BURST_FOR_S / speed)
            sim.garbage = cfg["garbage"]
            bursts, next_burst = bursts + 1, next_burst + BURST_EVERY_S
        else:
            time.sleep(min(0.05, max(0.0, (min(next_unplug, next_burst) - s) / speed)))
    sim.stop()
    wall = time.perf_counter() - t0
    cpu = time.process_time()
    conn.send({"sent": sim.samples_sent.tolist(), "dropped": sim.samples_dropped.tolist(),
               "garbage_events": sim.garbage_events, "corrupted": sim.corrupted,
               "unplugged_samples": sim.unplugged_samples, "unread_at_unplug_bytes": sim.unread_at_unplug,
               "pty_overflow_bytes": int(sum(p.dropped_bytes for p in sim.ports)),
               "pty_overflows": int(sum(p.overflows for p in sim.ports)),
               "bytes_written": int(sum(p.written for p in sim.ports)), "unplugs": unplugs, "bursts": bursts,
               "wall_s": wall, "cpu_s": cpu})
    conn.recv()  # keep the ptys open until the receiver has drained them
    sim.close()


# ------------------------------------------------------------------ receiver (this process)
def _rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


class StaleCounter:
    """Wraps ports.open_port for the readers: counts the queued bytes it discards as stale on open."""

    def __init__(self):
        self.bytes = 0
        self.opens = 0

    def __call__(self, name, baudrate=115200, timeout=0.05):
        import serial

        from gaip_mocap.gaip_blender.devices.ports import DeviceError
        try:
            ser = serial.serial_for_url(str(name), baudrate=baudrate, timeout=timeout)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DeviceError(f"{name}: cannot open: {exc}") from None
        try:
            self.bytes += ser.in_waiting
            ser.reset_input_buffer()
        except (serial.SerialException, OSError):
            pass
        self.opens += 1
        return ser


def soak(minutes=30.0, speed=10.0, protocol="gaip", drop=0.005, garbage=0.002, model=None, out=None, seed=0,
         progress=print):
    from gaip_mocap.gaip_blender.devices import reader as reader_mod
    from gaip_mocap.gaip_blender.devices.rig import FRESH, Rig, specs_for_ports
    from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
    from gaip_mocap.gaip_blender.takefile import TakeWriter, read_take

    if minutes <= 0 or speed <= 0:
        raise InputError("--minutes and --speed must be positive")
    fps = 60.0 * speed
    tmp = tempfile.TemporaryDirectory(prefix="gaip-soak-")
    take_path = Path(out) if out else Path(tmp.name) / "soak.gtake"
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe()
    cfg = {"speed": speed, "protocol": protocol, "drop": drop, "garbage": garbage, "seed": seed,
           "minutes": minutes, "link_dir": tmp.name}
    proc = ctx.Process(target=_simulator_main, args=(child, cfg), daemon=True)
    proc.start()
    info = parent.recv()
    stale = StaleCounter()
    real_open = reader_mod.open_port
    reader_mod.open_port = stale
    stream = None
    if model:
        from gaip_mocap.gaip_blender.engine import Engine
        stream = Engine(model).stream()
    writer = TakeWriter(take_path, 60.0, IMU_NAMES, metadata={"soak": cfg}, overwrite=bool(out))
    counts = {"fresh_frames": 0, "fresh_samples": 0, "write_errors": 0}
    eye, zero = np.tile(np.eye(3, dtype=np.float32), (6, 1, 1)), np.zeros((6, 3), np.float32)

    def on_frame(frame):
        valid = frame.state == FRESH
        counts["fresh_samples"] += int(valid.sum())
        counts["fresh_frames"] += bool(valid.all())
        writer.append(frame.index / 60.0, frame.quat, frame.acc, valid)
        if stream is not None:
            stream.push(eye, zero, valid)

    specs = specs_for_ports(protocol, info["paths"])
    # hold and keep the same number of frames as a real-time session (0.1 s and 10 s at 60 Hz)
    rig = Rig(specs, IMU_NAMES, fps=fps, hold_s=0.1 / speed, keep_s=10.0 / speed, on_frame=on_frame)
    rig.start()
    parent.send("go")
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    session = minutes * 60.0
    warm_at = min(0.1 * session, 120.0)  # session seconds: the rig's frame deque is full after 10
    rss, warm = [], None
    last_print = 0.0
    try:
        while not parent.poll(0.5):
            s = (time.perf_counter() - t0) * speed
            rss.append((s, _rss_mb()))
            if warm is None and s >= warm_at:
                warm = rss[-1]
                warm_cpu = (time.process_time(), time.perf_counter())
            if s - last_print >= 60.0:
                last_print = s
                progress(f"  {s / 60:5.1f} session-min: {rig.assembler.index} frames, {writer.frames} recorded, "
                         f"RSS {rss[-1][1]:.0f} MB")
        sim = parent.recv()
        time.sleep(0.5)  # let the readers drain the ptys
        cpu1, wall1 = time.process_time(), time.perf_counter()
        rss.append(((wall1 - t0) * speed, _rss_mb()))
        rig.stop()
        parent.send("done")
    finally:
        reader_mod.open_port = real_open
        rig.stop()
        writer.close()
        proc.join(10)
    asm = rig.assembler
    sent_all = int(np.sum(sim["sent"]))
    on_wire = sent_all - sim["unplugged_samples"]
    received = int(asm.samples.sum())
    per_sample = sim["bytes_written"] / max(1, on_wire)
    rejects = sum(r.decoder.stats.bad_checksum + r.decoder.stats.malformed + r.decoder.stats.incomplete
                  for r in rig.readers)
    reconnects = sum(max(0, r.opens - 1) for r in rig.readers)
    explained = {
        "corrupted_by_garbage": sim["corrupted"],
        "unread_in_pty_at_unplug": math.ceil(sim["unread_at_unplug_bytes"] / per_sample),
        "stale_on_reopen": math.ceil(stale.bytes / per_sample),
        "pty_overflow": math.ceil(sim["pty_overflow_bytes"] / per_sample) + sim["pty_overflows"],
        "partial_at_reconnect": reconnects * (1 if protocol == "witmotion" else 6),
    }
    lost = on_wire - received
    take = read_take(take_path)
    tail = [m for s, m in rss if warm and s >= warm[0]]
    slope = 0.0
    if warm and len(tail) > 2:
        xs = np.array([s for s, _ in rss if s >= warm[0]]) / 3600.0
        slope = float(np.polyfit(xs, np.array(tail), 1)[0])
    wall = wall1 - t0
    res = {
        "protocol": protocol, "session_minutes": minutes, "speed": speed, "real_seconds": round(wall, 1),
        "samples": {"generated": sent_all + int(np.sum(sim["dropped"])), "simulated_drops": int(np.sum(sim["dropped"])),
                    "sent_while_unplugged": sim["unplugged_samples"], "on_wire": on_wire, "received": received,
                    "lost": lost, "explained": explained, "unexplained": lost - sum(explained.values()),
                    "decoder_rejects": rejects, "garbage_events": sim["garbage_events"]},
        "frames": {"sensor_instants": int(np.max(np.asarray(sim["sent"]) + np.asarray(sim["dropped"]))),
                   "emitted": int(asm.index), "recorded": int(writer.frames), "in_take_file": len(take),
                   "lost_between_rig_and_take": int(asm.index) - int(writer.frames),
                   "all_six_fresh": counts["fresh_frames"], "deadline_frames": int(asm.deadline_frames),
                   "skipped_slots": int(asm.skipped_slots), "callback_errors": rig.callback_errors,
                   "take_damaged_records": take.damaged_records, "take_complete": take.complete,
                   "valid_samples_in_take": int(take.valid.sum()), "fresh_samples": counts["fresh_samples"],
                   "superseded_samples": received - counts["fresh_samples"]},
        "events": {"unplugs": sim["unplugs"], "reconnects": reconnects, "garbage_bursts": sim["bursts"]},
        "memory_mb": {"peak_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "after_warmup": warm[1] if warm else None, "end": rss[-1][1],
                      "growth_after_warmup": (rss[-1][1] - warm[1]) if warm else None,
                      "slope_mb_per_session_hour": slope, "warmup_session_s": warm_at},
        "cpu": {"receiver_pct_of_one_core": 100 * (cpu1 - cpu0) / wall,
                "receiver_pct_after_warmup": (100 * (cpu1 - warm_cpu[0]) / (wall1 - warm_cpu[1])) if warm else None,
                "simulator_pct_of_one_core": 100 * sim["cpu_s"] / max(sim["wall_s"], 1e-9),
                "cores": os.cpu_count()},
        "take": str(take_path) if out else None,
        "take_mb": take_path.stat().st_size / 1e6,
    }
    tmp.cleanup() if not out else None
    return res


def report(r):
    s, f, m, c = r["samples"], r["frames"], r["memory_mb"], r["cpu"]
    lines = [
        f"soak: {r['session_minutes']:g} session-minutes of {r['protocol']} at speed {r['speed']:g} "
        f"({r['real_seconds']:.0f} s real; rig at {60 * r['speed']:g} Hz)",
        f"samples: generated {s['generated']}, simulated drops {s['simulated_drops']}, sent while unplugged "
        f"{s['sent_while_unplugged']}, on the wire {s['on_wire']}, received {s['received']}, lost {s['lost']}",
        "  explained: " + ", ".join(f"{k} {v}" for k, v in s["explained"].items())
        + f"; UNEXPLAINED {s['unexplained']}",
        f"  decoder rejects {s['decoder_rejects']}, garbage events {s['garbage_events']}, unplugs "
        f"{r['events']['unplugs']}, reconnects {r['events']['reconnects']}, garbage bursts {r['events']['garbage_bursts']}",
        f"frames: sensor instants sent {f['sensor_instants']}, emitted {f['emitted']} (incl. 0.5 s drain), "
        f"recorded {f['recorded']}, in the take file {f['in_take_file']} "
        f"(lost between rig and take: {f['lost_between_rig_and_take']}), all six fresh {f['all_six_fresh']}, "
        f"deadline {f['deadline_frames']}, skipped slots {f['skipped_slots']}, callback errors {f['callback_errors']}",
        f"  take: {r['take_mb']:.1f} MB, damaged records {f['take_damaged_records']}, complete {f['take_complete']}, "
        f"valid samples {f['valid_samples_in_take']} (= fresh {f['fresh_samples']}); superseded "
        f"{f['superseded_samples']} (a second sample of a sensor within one frame: newest orientation kept, "
        "accelerations averaged, rig policy)",
        f"memory: peak RSS {m['peak_rss']:.0f} MB, after warm-up {m['after_warmup']:.0f} MB, end {m['end']:.0f} MB, "
        f"growth after warm-up {m['growth_after_warmup']:+.1f} MB (slope {m['slope_mb_per_session_hour']:+.2f} "
        f"MB per session-hour)" if m["after_warmup"] is not None else f"memory: peak RSS {m['peak_rss']:.0f} MB "
        "(session shorter than the warm-up)",
        f"cpu: receiver {c['receiver_pct_of_one_core']:.1f} % of one core at speed {r['speed']:g} "
        f"(~{c['receiver_pct_of_one_core'] / r['speed']:.1f} % per real-time session), simulator "
        f"{c['simulator_pct_of_one_core']:.1f} % (not counted), {c['cores']} cores",
    ]
    return lines


def run(args):
    if args.batch_bake:
        from ..soak_batch import batch_bake_soak, report as batch_report
        if args.batch_bake < 1 or args.frames < 2:
            raise InputError("--batch-bake and --frames must be positive")
        r = batch_bake_soak(args.batch_bake, args.frames, args.model, args.drop_actions, args.out,
                            progress=lambda line: print(line, flush=True))
        for line in batch_report(r):
            print(line)
        if args.json:
            print(json.dumps(r))
        return 0 if r["failed"] == 0 else 1
    r = soak(args.minutes, args.speed, args.protocol, args.drop, args.garbage, args.model, args.out, args.seed,
             progress=lambda line: print(line, flush=True))
    for line in report(r):
        print(line)
    if args.json:
        print(json.dumps(r))
    ok = (r["samples"]["unexplained"] <= 0 and r["frames"]["lost_between_rig_and_take"] == 0
          and r["frames"]["take_damaged_records"] == 0)
    print("targets: " + ("met" if ok else "NOT met") + " (no unexplained loss, every emitted frame recorded)")
    return 0 if ok else 1
