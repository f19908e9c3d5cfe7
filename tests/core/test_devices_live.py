"""Reader threads + rig over REAL pseudo-terminals fed by the simulator (no serial mocks)."""
import os
import time

import numpy as np
import pytest

from gaip_mocap.gaip_blender.devices.rig import FRESH, MISSING, Rig, specs_for_ports
from gaip_mocap.gaip_blender.devices.simulator import Simulator
from gaip_mocap.gaip_blender.rotations import geodesic_angle, quat_to_matrix
from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
from test_calibration import smooth_motion


pytestmark = pytest.mark.realtime


def specs(sim):
    return specs_for_ports(sim.protocol, sim.paths)


def wait_for(cond, timeout=3.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return False


@pytest.fixture
def make(tmp_path):
    made = []

    def _make(protocol, seconds=1.5, **kw):
        ori, acc = smooth_motion(T=int(seconds * 60) + 1)
        kw.setdefault("calibration_phase", False)
        sim = Simulator(ori, acc, protocol=protocol, seed=1, link_dir=str(tmp_path), **kw).open()
        rig = Rig(specs(sim), IMU_NAMES).start()
        made.append((sim, rig))
        assert wait_for(lambda: all(r.connected for r in rig.readers)), [r.last_error for r in rig.readers]
        return sim, rig

    yield _make
    for sim, rig in made:
        rig.stop()
        sim.close()


@pytest.mark.parametrize("protocol", ["witmotion", "gaip"])
def test_every_streamed_sample_arrives_and_frames_are_fresh(make, protocol):
    sim, rig = make(protocol, keep_log=True)
    sim.start()
    assert sim.wait(5.0)
    assert wait_for(lambda: np.array_equal(rig.assembler.samples, sim.samples_sent), 1.0), \
        (rig.assembler.samples, sim.samples_sent)
    frames = list(rig.frames)
    assert abs(len(frames) - 91) <= 4
    # Under CPU load a sample can miss its frame's deadline and be merged into the next one (held, not
    # lost: the sample-count equality above carries the no-loss claim), so freshness is a loose bound.
    assert np.mean([np.all(f.state == FRESH) for f in frames[2:-2]]) > 0.6
    last_sent = {s: q for _, s, q, _ in sim.log}
    time.sleep(0.05)   # the final frame may wait for its deadline
    got = rig.latest_frame().quat
    err = np.degrees(geodesic_angle(quat_to_matrix(got), quat_to_matrix(np.stack([last_sent[s] for s in range(6)]))))
    assert err.max() < 0.05
    st = rig.status()
    assert all(s["connected"] and s["bad_checksums"] == 0 for s in st)
    assert all(abs(s["rate_hz"] - 60) < 6 for s in st)


def test_unplugged_port_is_lost_keeps_frames_and_reconnects_when_it_returns(make):
    sim, rig = make("witmotion", seconds=6.0)
    sim.start()
    assert wait_for(lambda: rig.latest_frame() is not None and rig.latest_frame().index > 30)
    before = rig.latest_frame().index
    sim.unplug(2)
    assert wait_for(lambda: rig.status()[2]["state"] == "lost", 1.0)
    assert not os.path.exists(sim.paths[2])
    assert wait_for(lambda: rig.latest_frame().state[2] == MISSING, 1.0)
    mid = rig.latest_frame()
    assert np.all(mid.state[[0, 1, 3, 4, 5]] == FRESH)
    time.sleep(0.3)
    # frames kept flowing at 60 Hz while it was gone, nothing that arrived was dropped
    idx = [f.index for f in rig.frames]
    assert idx == list(range(idx[0], idx[-1] + 1)) and idx[0] <= before
    sim.replug(2)
    n_before = int(rig.assembler.samples[2])
    assert wait_for(lambda: rig.status()[2]["state"] == "ok", 2.0)
    assert wait_for(lambda: rig.latest_frame().state[2] == FRESH, 1.0)
    assert rig.assembler.samples[2] > n_before
    st = rig.status()[2]
    assert st["connected"] and st["reconnects"] == 1
    kinds = [(e[1], e[2]) for e in rig.events if e[2] == sim.paths[2]]
    assert kinds == [("connected", sim.paths[2]), ("lost", sim.paths[2]), ("connected", sim.paths[2])]


def test_garbage_burst_causes_no_crash_and_a_bounded_loss(make):
    sim, rig = make("gaip", seconds=2.0)
    sim.start()
    assert wait_for(lambda: rig.latest_frame() is not None and rig.latest_frame().index > 20)
    rng = np.random.default_rng(0)
    junk = rng.integers(0, 256, 3000, dtype=np.uint8)
    junk[rng.random(3000) < 0.05] = ord("$")
    junk[rng.random(3000) < 0.02] = ord("\n")
    with sim._lock:
        sim.ports[0].write(junk.tobytes())
    assert sim.wait(5.0)
    assert wait_for(lambda: np.all(rig.assembler.samples >= sim.samples_sent - 2), 1.0)
    lost = sim.samples_sent - rig.assembler.samples
    assert np.all(lost >= 0) and lost.sum() <= 2, lost
    st = rig.readers[0].decoder.stats
    assert st.garbage_bytes > 1000 and st.malformed + st.bad_checksum > 0
    assert rig.readers[0].connected and rig.latest_frame().state.tolist() == [FRESH] * 6


def test_simulated_drops_and_garbage_are_counted_not_fatal(make):
    sim, rig = make("witmotion", seconds=2.0, drop=0.05, garbage=0.05)
    sim.start()
    assert sim.wait(5.0)
    time.sleep(0.1)
    got = rig.assembler.samples
    assert np.all(got <= sim.samples_sent) and np.all(got >= 0.85 * sim.samples_sent)
    assert sum(s["bad_checksums"] + s["garbage_bytes"] for s in rig.status()) > 0
    assert sim.samples_dropped.sum() > 0 and sim.garbage_events > 0
    assert all(r.connected for r in rig.readers)
