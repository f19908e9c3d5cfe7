"""Rig frame policy on synthetic arrival stamps (no threads, no ports): what frames contain and when."""
import numpy as np

from gaip_mocap.gaip_blender.devices.rig import FRESH, HELD, MISSING, FrameAssembler
from gaip_mocap.gaip_blender.devices.sample import Sample


def run(streams, until, fps=60.0, hold_s=0.1, groups=None):
    """streams: list per sensor of arrival times. Feeds them in time order like the rig thread does."""
    asm = FrameAssembler(len(streams), fps=fps, hold_s=hold_s, groups=groups)
    events = sorted((t, s, i) for s, ts in enumerate(streams) for i, t in enumerate(ts))
    frames = []
    for t, s, i in events:
        # the rig thread also wakes at next_deadline() when no sample comes
        while asm.next_deadline() is not None and asm.next_deadline() < t:
            frames += asm.poll(asm.next_deadline())
        frames += asm.poll(t)
        asm.add(Sample(s, t, np.array([1.0, 0, 0, 0]), np.array([float(i), 0.0, 0.0])))
        frames += asm.poll(t)
    # the thread also wakes at deadlines with no sample
    t = events[-1][0]
    while t < until:
        t = min(until, asm.next_deadline())
        frames += asm.poll(t)
        t += 1e-6
    return asm, frames


def test_sixty_hz_sensors_with_random_phases_give_one_fresh_frame_per_cycle_without_waiting():
    rng = np.random.default_rng(0)
    phases = rng.uniform(0, 1 / 60, 6)
    streams = [p + np.arange(600) / 60 + rng.normal(0, 0.0005, 600) for p in phases]
    asm, frames = run(streams, until=10.0)
    core = frames[5:-5]
    assert abs(len(frames) - 600) <= 3
    assert np.mean([np.all(f.state == FRESH) for f in core]) > 0.97
    # a frame is published at the arrival of the sample that completes it
    lat = np.array([f.t_emit - f.newest_arrival() for f in core if f.trigger == "complete"])
    assert len(lat) > 0.95 * len(core) and lat.max() < 1e-9


def test_fast_sensors_are_resampled_to_sixty_hz_with_averaged_acceleration():
    streams = [0.0013 * s + np.arange(2000) / 200 for s in range(6)]
    asm, frames = run(streams, until=10.0)
    rate = (len(frames) - 1) / (frames[-1].t - frames[0].t)
    assert abs(rate - 60.0) < 0.5
    spacing = np.diff([f.t for f in frames[10:-10]])
    assert np.all(np.abs(spacing - 1 / 60) < 0.2 / 60)
    assert np.mean([np.all(f.state == FRESH) for f in frames[10:-10]]) > 0.99
    # acc is the sample index in x: a frame averaging 3-4 new samples lies strictly between them
    for prev, f in zip(frames[10:60], frames[11:61]):
        assert 2.5 <= f.acc[0, 0] - prev.acc[0, 0] <= 4.5


def test_a_silent_sensor_is_held_then_missing_and_does_not_stall_the_others():
    streams = [np.arange(600) / 60 + 0.001 * s for s in range(6)]
    streams[2] = streams[2][:300]        # sensor 2 stops at t = 5 s
    asm, frames = run(streams, until=10.0, hold_s=0.1)
    assert abs(len(frames) - 600) <= 3
    after = [f for f in frames if f.t > 5.0]
    states = np.array([f.state[2] for f in after])
    n_held = int(np.sum(states == HELD))
    assert 1 <= n_held <= 7                      # ~hold_s of frames, then
    assert np.all(states[n_held + 1:] == MISSING)
    assert all(np.all(f.state[[0, 1, 3, 4, 5]] == FRESH) for f in after[10:])
    # once it is not live, frames are published on completion again, not at deadlines
    assert np.mean([f.trigger == "complete" for f in after[10:]]) > 0.98
    assert not after[-1].valid[2] and after[-1].valid[0]


def test_frames_continue_when_every_sensor_is_gone():
    streams = [np.arange(120) / 60 + 0.001 * s for s in range(6)]
    asm, frames = run(streams, until=4.0)
    late = [f for f in frames if f.t > 2.5]
    assert abs(len(late) - 90) <= 3
    assert all(np.all(f.state == MISSING) and f.trigger == "deadline" for f in late)


def test_grid_locks_to_a_sensor_clock_that_runs_slow():
    streams = [np.arange(1200) / 59.9 + 0.002 * s for s in range(6)]
    asm, frames = run(streams, until=1199 / 59.9)
    tail = frames[60:-5]
    assert np.mean([np.all(f.state == FRESH) for f in tail]) > 0.99
    assert abs(len(frames) - 1200) <= 3


def test_hub_bursts_with_jitter_and_late_bursts_stay_locked_one_burst_per_frame():
    rng = np.random.default_rng(5)
    base = np.arange(900) / 60 + rng.normal(0, 0.002, 900)
    late = rng.random(900) < 0.03
    base[late] += 0.012                               # the odd late burst
    streams = [base + 3e-4 * s for s in range(6)]     # six lines of one burst, one after the other
    asm, frames = run(streams, until=15.0, groups=[list(range(6))])
    core = frames[30:-5]
    lat = np.array([f.t_emit - f.newest_arrival() for f in core if np.isfinite(f.newest_arrival())])
    assert np.mean(lat < 1e-9) > 0.9          # most frames: published by the completing sample
    assert np.percentile(lat, 99) < 0.003     # after a late burst the grid catches up within ms
    spread = np.array([np.ptp(f.arrival) for f in core])
    assert np.mean(spread < 0.002) > 0.97          # a frame is one burst, not two halves
    # a burst later than the deadline costs one HELD frame; the grid then absorbs that slot gently
    assert 0 <= len(frames) - 900 <= late.sum()
    assert np.diff([f.t for f in frames]).min() > 0.9 / 60
