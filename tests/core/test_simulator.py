"""The `simulate` command and the Simulator class over real pseudo-terminals."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import serial

from gaip_mocap.gaip_blender import calibration as cal
from gaip_mocap.gaip_blender.devices import gaip_line, witmotion
from gaip_mocap.gaip_blender.devices.rig import PortSpec, Rig
from gaip_mocap.gaip_blender.devices.simulator import Simulator
from gaip_mocap.gaip_blender.rotations import geodesic_angle
from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
from gaip_mocap.gaip_blender.takefile import TakeWriter, identity_calibration
from gaip_mocap.gaip_blender.rotations import matrix_to_quat
from test_calibration import smooth_motion
from conftest import default_sigint  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def write_take(path, seconds=3.0):
    ori, acc = smooth_motion(T=int(seconds * 60))
    with TakeWriter(path, 60.0, IMU_NAMES, calibration=identity_calibration(6)) as w:
        w.append_many(np.arange(len(ori)) / 60.0, matrix_to_quat(ori), acc)
    return ori, acc


def test_cli_streams_a_take_that_calibrates_back_to_the_hidden_truth(tmp_path):
    take = tmp_path / "walk.gtake"
    ori, acc = write_take(take)
    cmd = [sys.executable, "-m", "gaip_blender", "simulate", str(take), "--protocol", "gaip", "--json",
           "--seed", "7", "--hold-s", "1", "--tpose-s", "1"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_sigint)
    try:
        info = json.loads(proc.stdout.readline())
        assert [p["label"] for p in info["ports"]] == ["hub"]
        assert [p["name"] for p in info["phases"]] == ["hold", "tpose", "motion"]
        path = info["ports"][0]["path"]
        dec = gaip_line.GaipLineDecoder()
        samples = []
        with serial.Serial(path, timeout=0.05) as ser:
            t_end = time.monotonic() + 2.0
            while time.monotonic() < t_end:
                samples += dec.feed(ser.read(ser.in_waiting or 1), time.monotonic())
        assert dec.stats.bad_checksum == 0 and {s.sensor for s in samples} == set(range(6))
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=5)
    assert proc.returncode == 130, err
    assert not os.path.exists(path)
    # group by the hub's timestamps, then calibrate on the two phases
    t0 = min(s.t_device for s in samples)
    t = np.array([s.t_device - t0 for s in samples])
    rate = np.sum(np.array([s.sensor for s in samples]) == 0) / (t.max() - t.min())
    assert 50 < rate < 70

    def window(a, b):
        sel = [s for s, ti in zip(samples, t) if a <= ti < b]
        n = min(sum(1 for s in sel if s.sensor == k) for k in range(6))
        q = np.stack([np.stack([s.quat for s in sel if s.sensor == k][:n]) for k in range(6)], axis=1)
        x = np.stack([np.stack([s.acc for s in sel if s.sensor == k][:n]) for k in range(6)], axis=1)
        return q, x, None

    c = cal.calibrate(window(0.2, 0.8), window(1.2, 1.8))
    truth = Simulator(ori, acc, protocol="gaip", seed=7)     # the same seed hides the same truth
    assert np.degrees(geodesic_angle(c.R_GI, truth.R_GI)).max() < 2.0
    assert np.degrees(geodesic_angle(c.R_BS, truth.R_BS)).max() < 2.0


def test_cli_reports_bad_input_clearly(tmp_path):
    def run(*a):
        return subprocess.run([sys.executable, "-m", "gaip_blender", "simulate", *a], cwd=ROOT,
                              capture_output=True, text=True, timeout=30)
    r = run(str(tmp_path / "nope.gtake"), "--protocol", "witmotion")
    assert r.returncode == 1 and "nope.gtake: file not found" in r.stderr
    np.savez(tmp_path / "clip.npz", ori=np.zeros((5, 6, 3, 3)))
    r = run(str(tmp_path / "clip.npz"), "--protocol", "gaip")
    assert r.returncode == 1 and "clip.npz" in r.stderr and "acc" in r.stderr
    r = run(str(tmp_path / "clip.npz"), "--protocol", "gaip", "--drop", "2")
    assert r.returncode == 1 and "--drop" in r.stderr


@pytest.mark.realtime
def test_witmotion_rate_config_from_the_host_changes_the_sensor_rate(tmp_path):
    ori, acc = smooth_motion(T=301)
    sim = Simulator(ori, acc, protocol="witmotion", seed=3, calibration_phase=False, link_dir=str(tmp_path)).open()
    rig = Rig([PortSpec(p, "witmotion", sensor=i) for i, p in enumerate(sim.paths)]).start()
    try:
        deadline = time.monotonic() + 3
        while not all(r.connected for r in rig.readers) and time.monotonic() < deadline:
            time.sleep(0.01)
        sim.start()
        time.sleep(0.3)
        assert rig.readers[0].write(witmotion.rate_commands(100))
        time.sleep(0.2)
        n0, t0 = rig.assembler.samples.copy(), time.perf_counter()
        time.sleep(1.0)
        rates = (rig.assembler.samples - n0) / (time.perf_counter() - t0)
    finally:
        rig.stop()
        sim.close()
    assert (0, witmotion.REG_RATE, witmotion.RATE_CODES[100]) in sim.host_commands
    assert 90 < rates[0] < 110          # the reconfigured sensor
    assert np.all((50 < rates[1:]) & (rates[1:] < 70))   # the others untouched
    assert not any(os.path.exists(p) for p in sim.paths)
