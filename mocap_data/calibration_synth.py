"""A synthesised calibration session: the hold and the T-pose the live wizard asks a performer for
(gaip_blender.live.wizard, docs/references.md#calibration), recorded by sensors strapped on with the
take's mounting offsets (imu_realism), calibrated by the project's own gaip_blender.calibration and
applied to the take's raw readings.

What is simulated, in order (one continuous recording, so the realism effects see one sensor set):
- hold (`hold_s`): the held sensor(s) in the hand in `hold_alignment`, off by `hold_deg` (a rotation
  about a random axis); the body stands in the imperfect T-pose;
- T-pose (`tpose_s`): SMPL's rest pose with every joint (the root too: the performer's own tilt and
  heading against the model frame) turned about a random axis by `tpose_deg`;
- `transition_s` from the T-pose to the take's first frame (slerp per joint), then the take.
The sensors report in a z-up IMU world frame with a random heading (like the simulator,
gaip_blender.devices.simulator): R_IS = R_GI^T R_MS and free acceleration a_I = R_GI^T a_M.
`calibrate()` gets the hold and T-pose windows less `margin_s` at each end (what a performer
settling in leaves out), and `Calibration.apply` turns the take's raw readings into what the engine
reads.

Residual per sensor: the mean angle, over the take, between the calibrated sensor orientation without
per-frame noise and the bone's true orientation. Without calibration it is the mounting offset
itself; with a perfect T-pose and hold it is ~0; with an imperfect one it is what the T-pose got
wrong of that bone (the joint errors compound along the chain) plus the hold's frame error.
"""
from dataclasses import asdict, dataclass, replace

import numpy as np

from gaip_mocap.gaip_blender.calibration import DEFAULT_HELD, HOLD_ALIGNMENTS, calibrate
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.gaip_blender.rotations import (axis_angle_to_matrix, axis_rotation, geodesic_angle,
                                               matrix_to_quat, quat_to_matrix, slerp)
from gaip_mocap.gaip_blender.skeleton import IMU_JOINTS, IMU_NAMES, NUM_JOINTS

from .imu_realism import Realism
from .imu_synth import synthesize_from_fk


@dataclass(frozen=True)
class Session:
    tpose_deg: float = 3.0       # every joint of the performer's T-pose off by this angle (random axis)
    hold_deg: float = 2.0        # the held sensor off its alignment by this angle (random axis)
    hold_s: float = 3.0
    tpose_s: float = 3.0
    transition_s: float = 1.0
    margin_s: float = 0.3
    held: tuple = DEFAULT_HELD
    hold_alignment: str = "model"

    def __post_init__(self):
        for key in ("tpose_deg", "hold_deg", "margin_s", "transition_s"):
            v = getattr(self, key)
            if not np.isfinite(v) or v < 0:
                raise InputError(f"{key} must be a finite number >= 0, not {v!r}", field=key)
        for key in ("hold_s", "tpose_s"):
            if not getattr(self, key) > 2 * self.margin_s:
                raise InputError(f"{key} must be longer than twice margin_s", field=key)

    def as_dict(self):
        d = asdict(self)
        d["held"] = [IMU_NAMES[i] for i in self.held]
        return d


def random_turns(rng, deg, n):
    """n rotations about random axes by exactly `deg` degrees."""
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    return axis_angle_to_matrix(axis * np.radians(deg))


def imu_world_to_model(heading):
    """R_GI of a z-up IMU world with this heading (radians); as gaip_blender.devices.simulator."""
    return axis_rotation("Y", heading) @ axis_rotation("X", -np.pi / 2)


def _session_motion(local_rots, trans, fps, tpose, session):
    """Local rotations and translation of hold + T-pose + transition + take; frame counts."""
    n_hold, n_tpose = int(round(session.hold_s * fps)), int(round(session.tpose_s * fps))
    n_move = int(round(session.transition_s * fps))
    still = np.broadcast_to(tpose, (n_hold + n_tpose,) + tpose.shape)
    if n_move:
        w = (np.arange(1, n_move + 1) / (n_move + 1))
        w = w * w * (3 - 2 * w)   # smoothstep: the performer starts and ends the move at rest
        q = slerp(matrix_to_quat(tpose)[None], matrix_to_quat(local_rots[0])[None], w[:, None])
        move = quat_to_matrix(q)
    else:
        move = np.zeros((0,) + tpose.shape)
    rots = np.concatenate([still, move, local_rots])
    tr = np.concatenate([np.broadcast_to(trans[0], (n_hold + n_tpose + n_move, 3)), trans])
    return rots, tr, (n_hold, n_tpose, n_move)


def calibrated_take(local_rots, trans, fps, realism=None, seed=0, session=Session(), sensor_labels=IMU_NAMES):
    """A take's IMUs as the engine reads them after a synthesised calibration session.

    local_rots (T,24,3,3), trans (T,3): the take. realism: imu_realism.Realism (None: clean sensors);
    seed: the realism's seed (the same seed gives the same mounting, bias and site offsets as
    imu_synth.synthesize of the take alone), the session's own randomness (T-pose, hold, heading) is
    drawn from [seed, 1]. Returns (ori (T,6,3,3), acc (T,6,3), report dict: per_sensor_deg,
    mean_deg, uncorrected_per_sensor_deg, uncorrected_mean_deg, session, calibration (to_dict)).
    Raises gaip_blender.calibration.CalibrationError if the calibration rejects the session.
    """
    local_rots = np.asarray(local_rots, dtype=np.float64)
    trans = np.asarray(trans, dtype=np.float64)
    realism = realism or Realism()
    rng = np.random.default_rng([int(seed), 1])
    tpose = random_turns(rng, session.tpose_deg, NUM_JOINTS)
    hold_err = random_turns(rng, session.hold_deg, len(session.held))
    r_gi = imu_world_to_model(rng.uniform(-np.pi, np.pi))

    rots, tr, (n_hold, n_tpose, n_move) = _session_motion(local_rots, trans, fps, tpose, session)
    glob, pos = forward_kinematics(rots, tr)
    ori_m, acc_m = synthesize_from_fk(glob, pos, fps, rng=seed, realism=realism)
    # the same sensors without per-frame effects (each effect has its own generator: same mounting)
    steady = Realism(mount_deg=realism.mount_deg, mount_min_deg=realism.mount_min_deg,
                     mount_max_deg=realism.mount_max_deg)
    ori_clean, _ = synthesize_from_fk(glob, pos, fps, rng=seed, realism=steady)

    align = HOLD_ALIGNMENTS[session.hold_alignment]
    for k, s in enumerate(session.held):   # in the hand during the hold, per-frame noise kept
        noise = np.swapaxes(ori_clean[:n_hold, s], -1, -2) @ ori_m[:n_hold, s]
        ori_m[:n_hold, s] = align @ hold_err[k] @ noise
    r_ig = r_gi.T
    quat = matrix_to_quat(r_ig @ ori_m)
    acc_i = np.einsum("ij,tsj->tsi", r_ig, acc_m)

    m = int(round(session.margin_s * fps))
    hold = slice(m, n_hold - m)
    tp = slice(n_hold + m, n_hold + n_tpose - m)
    take = slice(n_hold + n_tpose + n_move, None)
    cal = calibrate((quat[hold], acc_i[hold], None), (quat[tp], acc_i[tp], None), held=session.held,
                    hold_alignment=session.hold_alignment, sensor_labels=sensor_labels)
    ori, acc = cal.apply(quat[take], acc_i[take])

    bone = glob[take][:, list(IMU_JOINTS)]
    seen = cal.R_GI @ r_ig @ ori_clean[take] @ cal.R_BS
    resid = np.degrees(geodesic_angle(seen, bone)).mean(axis=0)
    raw = np.degrees(geodesic_angle(ori_clean[take], bone)).mean(axis=0)
    labels = list(sensor_labels)
    report = {"per_sensor_deg": {k: round(float(v), 3) for k, v in zip(labels, resid)},
              "mean_deg": round(float(resid.mean()), 3),
              "uncorrected_per_sensor_deg": {k: round(float(v), 3) for k, v in zip(labels, raw)},
              "uncorrected_mean_deg": round(float(raw.mean()), 3),
              "session": session.as_dict(),
              "calibration": {k: v for k, v in cal.to_dict().items() if k != "created"}}
    return ori, acc, report


def aggregate(reports):
    """Per-sequence reports -> {per_sensor_deg: {label: {mean, std}}, mean_deg: {mean, std}, uncorrected_...}."""
    def stat(values):
        v = np.asarray(values, dtype=np.float64)
        return {"mean": float(v.mean()), "std": float(v.std())}

    if not reports:
        return None
    labels = list(reports[0]["per_sensor_deg"])
    out = {}
    for key in ("per_sensor_deg", "uncorrected_per_sensor_deg"):
        out[key] = {k: stat([r[key][k] for r in reports]) for k in labels}
    for key in ("mean_deg", "uncorrected_mean_deg"):
        out[key] = stat([r[key] for r in reports])
    out["session"] = reports[0]["session"]
    return out


def session_from(tpose_deg=None, hold_deg=None, **kw):
    """A Session with the given settings (None keeps the default)."""
    s = Session(**kw)
    changes = {k: v for k, v in (("tpose_deg", tpose_deg), ("hold_deg", hold_deg)) if v is not None}
    return replace(s, **changes) if changes else s
