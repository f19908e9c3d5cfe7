"""Virtual IMUs on analytic motion (no mocap files needed)."""
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from gaip_mocap.gaip_blender import rotations as R
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.mocap_data.imu_realism import Realism
from gaip_mocap.mocap_data.imu_synth import free_acceleration, sensor_sites, site_offsets, synthesize
from gaip_mocap.gaip_blender.skeleton import IMU_JOINTS, IMU_NAMES, rest_joints

FPS = 60.0


def motion(local_rots, trans):
    return SimpleNamespace(local_rots=local_rots, trans=trans, fps=FPS)


def still(T):
    return np.tile(np.eye(3), (T, 24, 1, 1)), np.zeros((T, 3))


def test_orientation_is_global_rotation_of_imu_joints():
    rng = np.random.default_rng(3)
    local = R.axis_angle_to_matrix(rng.normal(scale=0.4, size=(50, 24, 3)))
    trans = rng.normal(size=(50, 3))
    ori, acc = synthesize(motion(local, trans))
    glob, _ = forward_kinematics(local, trans)
    assert ori.shape == (50, 6, 3, 3) and acc.shape == (50, 6, 3)
    assert np.allclose(ori, glob[:, list(IMU_JOINTS)])


@pytest.mark.parametrize("joint,sensor", [(16, 0), (17, 1), (1, 2), (2, 3)])
def test_constant_angular_velocity_gives_centripetal_acceleration(joint, sensor):
    """Shoulder/hip spinning about world z at omega: site acceleration = omega^2 r toward the axis."""
    T, omega = 240, 2 * np.pi * 0.5
    local, trans = still(T)
    t = np.arange(T) / FPS
    local[:, joint] = R.axis_rotation("Z", omega * t)
    _, acc = synthesize(motion(local, trans))
    glob, pos = forward_kinematics(local, trans)
    site = sensor_sites(glob, pos)[:, sensor]
    radial = site - pos[:, joint]
    radial[:, 2] = 0.0  # distance from the z axis through the joint
    r = np.linalg.norm(radial, axis=-1)
    inner = slice(4, T - 4)  # frames with the n = 4 difference
    mag = np.linalg.norm(acc[inner, sensor], axis=-1)
    rel_err = np.abs(mag - omega ** 2 * r[inner]) / (omega ** 2 * r[inner])
    assert r.min() > 0.1
    assert rel_err.max() < 0.01
    cos = np.sum(acc[inner, sensor] * -radial[inner], -1) / (mag * r[inner])
    assert cos.min() > 0.9999  # points at the axis
    # the pelvis does not move
    assert np.abs(acc[:, 5]).max() < 1e-9


def test_constant_velocity_root_gives_zero_everywhere():
    T = 100
    local, _ = still(T)
    trans = np.outer(np.arange(T) / FPS, [1.3, -0.2, 2.5])
    _, acc = synthesize(motion(local, trans))
    assert np.abs(acc).max() < 1e-9


def test_constant_acceleration_exact_at_the_ends_too():
    """A parabola has an exact second difference for n = 1 and n = 4, so the end fallback is checked."""
    T = 30
    local, _ = still(T)
    a = np.array([0.5, -9.0, 2.0])
    t = np.arange(T) / FPS
    trans = 0.5 * t[:, None] ** 2 * a
    _, acc = synthesize(motion(local, trans))
    assert np.allclose(acc, a, atol=1e-6)


def test_end_frames_use_n1_difference():
    p = np.zeros((20, 3))
    p[2, 0] = 1.0  # spike near the start: only the n = 1 window (frames 1..3) sees it
    a = free_acceleration(p, FPS)
    assert a[1, 0] == pytest.approx(FPS ** 2)
    assert a[2, 0] == pytest.approx(-2 * FPS ** 2)
    assert a[0, 0] == a[1, 0]
    assert a[6, 0] == pytest.approx(FPS ** 2 / 16)  # n = 4 window at frame 6 reaches frame 2
    assert a[10, 0] == 0.0
    assert np.all(free_acceleration(np.ones((2, 3)), FPS) == 0)


def test_sites_lie_on_their_bones():
    rest = rest_joints()
    s = site_offsets()
    # forearm 80 % from elbow to wrist, lower leg just below the knee
    assert np.allclose(rest[18] + s[0], rest[18] + 0.8 * (rest[20] - rest[18]))
    assert np.allclose(rest[4] + s[2], rest[4] + 0.15 * (rest[7] - rest[4]))
    assert s[3][1] < 0 and np.linalg.norm(s[3]) < 0.1


def wiggle(T=200, seed=0):
    t = np.arange(T) / FPS
    local, trans = still(T)
    local[:, 16] = R.axis_rotation("Z", 0.8 * np.sin(2 * t))
    local[:, 1] = R.axis_rotation("X", 0.5 * np.sin(3 * t))
    trans[:, 2] = 0.7 * t
    return motion(local, trans)


def test_realism_is_seeded_and_effects_are_independent():
    m = wiggle()
    clean_ori, clean_acc = synthesize(m)
    full = Realism.parse("realistic")
    o1, a1 = synthesize(m, rng=7, realism=full)
    o2, a2 = synthesize(m, rng=np.random.default_rng(7), realism=full)
    o3, a3 = synthesize(m, rng=8, realism=full)
    assert np.array_equal(a1, a2) and np.array_equal(o1, o2)
    assert not np.allclose(a1, a3)
    # turning on acc noise alone: the noise equals (realistic - realistic without acc noise)
    _, noise_only = synthesize(m, rng=7, realism=Realism(acc_noise=0.15))
    no_noise = Realism(**{**full.as_dict(), "acc_noise": 0.0})
    _, a_wo = synthesize(m, rng=7, realism=no_noise)
    assert np.allclose(a1 - a_wo, noise_only - clean_acc)
    assert np.std(noise_only - clean_acc) == pytest.approx(0.15, rel=0.1)


def test_mount_offset_is_constant_and_noise_has_the_asked_size():
    m = wiggle()
    clean, _ = synthesize(m)
    ori, _ = synthesize(m, rng=1, realism=Realism(mount_deg=8))
    rel = np.swapaxes(clean, -1, -2) @ ori
    assert np.allclose(rel, rel[:1], atol=1e-9)
    assert np.degrees(R.geodesic_angle(np.eye(3), rel[0])).max() > 1
    ori, _ = synthesize(m, rng=1, realism=Realism(ori_noise_deg=1.0))
    aa = R.matrix_to_axis_angle(np.swapaxes(clean, -1, -2) @ ori)
    assert np.degrees(np.std(aa)) == pytest.approx(1.0, rel=0.1)


def test_bias_misplacement_and_jitter_keep_a_still_body_plausible():
    T = 120
    local, trans = still(T)
    local[:] = R.axis_angle_to_matrix(np.random.default_rng(0).normal(scale=0.3, size=(24, 3)))
    m = motion(local, trans)
    _, acc = synthesize(m, rng=2, realism=Realism(site_cm=3, jitter_ms=3))
    assert np.abs(acc).max() < 1e-9  # nothing moves, so no acceleration anywhere
    ori, acc = synthesize(m, rng=2, realism=Realism(acc_bias=0.2))
    assert np.allclose(acc, acc[:1])  # constant bias
    assert 0.01 < np.abs(acc[0]).max() < 1.5


def test_jitter_and_misplacement_perturb_moving_acc_mildly():
    m = wiggle()
    _, clean = synthesize(m)
    _, jit = synthesize(m, rng=4, realism=Realism(jitter_ms=3))
    _, mis = synthesize(m, rng=4, realism=Realism(site_cm=3))
    for noisy in (jit, mis):
        diff = np.linalg.norm(noisy - clean, axis=-1)
        assert 0 < np.median(diff) < 0.2 * np.median(np.linalg.norm(clean, axis=-1)) + 1e-3


def test_noise_spec_parsing():
    assert Realism.parse("none").active() is False
    r = Realism.parse("acc=0.1, mount=5,jitter=2")
    assert (r.acc_noise, r.mount_deg, r.jitter_ms, r.site_cm) == (0.1, 5.0, 2.0, 0.0)
    for bad in ("acc", "loud=1", "acc=x", "acc=-1", "acc=nan"):
        with pytest.raises(InputError):
            Realism.parse(bad)


def test_synth_writes_a_take_with_ground_truth(tmp_path):
    from gaip_mocap.devtools.commands.synth import write_take
    from gaip_mocap.gaip_blender.takefile import read_take
    m = wiggle(T=150)
    m.name, m.subject, m.licence, m.source = "w", "s1", "CC0", "test"
    target = tmp_path / "sub" / "w.gtake"
    n = write_take(m, target, seed=3, realism=Realism.parse("light"), source_file="x.bvh")
    take = read_take(target)
    ori, acc = synthesize(m, rng=3, realism=Realism.parse("light"))
    assert n == len(take) == 150 and take.complete
    assert np.abs(R.quat_to_matrix(take.quat) - ori).max() < 1e-5
    assert np.abs(take.acc - acc).max() < 1e-4 * max(1.0, np.abs(acc).max())
    assert np.abs(take.gt_pose - m.local_rots).max() < 1e-6 and np.abs(take.gt_trans - m.trans).max() < 1e-6
    assert take.calibration["method"] == "identity" and take.sensor_labels == list(IMU_NAMES)
    assert take.metadata["seed"] == 3 and take.metadata["noise"]["mount_deg"] == 3
    assert np.allclose(np.diff(take.timestamps), 1 / 60)
    with pytest.raises(InputError, match="exists"):
        write_take(m, target, seed=3, realism=Realism())


def test_synth_plan(tmp_path):
    from gaip_mocap.devtools.commands.synth import plan
    src = tmp_path / "in"
    for rel in ("a/x.bvh", "b/x.bvh", "c.amc"):
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        (src / rel).write_text("")
    lister = lambda root: [p for p in Path(root).rglob("*") if p.is_file()]  # noqa: E731
    jobs = plan([src], tmp_path / "out", lister)
    assert [t.relative_to(tmp_path / "out").as_posix() for _, t in jobs] == ["a/x.gtake", "b/x.gtake", "c.gtake"]
    single = plan([src / "c.amc"], tmp_path / "one.gtake", lister)
    assert single == [(src / "c.amc", tmp_path / "one.gtake")]
    with pytest.raises(InputError, match="single"):
        plan([src], tmp_path / "one.gtake", lister)
    with pytest.raises(InputError, match="no such"):
        plan([tmp_path / "missing.bvh"], tmp_path / "o", lister)


def test_synth_take_drops_a_tpose_first_frame(tmp_path):
    from gaip_mocap.devtools.commands.synth import write_take
    from gaip_mocap.gaip_blender.takefile import read_take
    m = wiggle(T=100)
    m.local_rots[0] = np.eye(3)
    m.local_rots[0, 16] = R.axis_rotation("Z", 1.5)  # reference frame far from the motion
    write_take(m, tmp_path / "t.gtake", seed=0, realism=Realism())
    take = read_take(tmp_path / "t.gtake")
    assert len(take) == 99 and take.metadata["trimmed"] == [1, 0]
    assert np.abs(take.gt_pose - m.local_rots[1:]).max() < 1e-6
    assert np.abs(take.acc).max() < 50  # no spike from the discarded jump


FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "mocap"


@pytest.mark.skipif(not FIXTURES.is_dir(), reason="mocap fixtures not present")
def test_cli_synth_on_real_fixture_clips(tmp_path, capsys):
    from gaip_mocap.devtools.cli import main
    from gaip_mocap.gaip_blender.takefile import read_take
    out = tmp_path / "takes"
    assert main(["synth", str(FIXTURES), "--out", str(out), "--seed", "5"]) == 0
    takes = sorted(out.rglob("*.gtake"))
    assert len(takes) >= 3
    for path in takes:
        take = read_take(path)
        glob, _ = forward_kinematics(take.gt_pose, take.gt_trans)
        # clean synthesis: the raw quaternion is the model-frame orientation of the IMU joint
        assert np.abs(R.quat_to_matrix(take.quat) - glob[:, list(IMU_JOINTS)]).max() < 1e-4
        assert take.calibration["method"] == "identity" and take.complete
    assert main(["synth", str(FIXTURES), "--out", str(out)]) == 1  # refuses to overwrite
    assert "already exists" in capsys.readouterr().err
    assert main(["synth", str(FIXTURES), "--out", str(out), "--noise", "loud=3"]) == 1
