"""Optional sensor realism for synthetic IMUs: noise, bias, mounting offsets, site misplacement, jitter.

Each effect draws from its own Generator spawned from the caller's seed in a fixed order, so turning
one effect on or off never changes the random numbers of another.

Mounting: `mount_deg` draws a normal rotation vector per sensor (std per axis); `mount_min_deg` /
`mount_max_deg` instead turn each sensor about a random axis by an angle uniform in [min, max] (the
`field` preset: straps 10-20 degrees off, which a calibration must remove; see
mocap_data.calibration_synth). The two forms exclude each other.
"""
from dataclasses import asdict, dataclass, fields

import numpy as np

from gaip_mocap.gaip_blender import rotations as R
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.skeleton import IMU_JOINTS, REST_OFFSETS

from .imu_kinematics import free_acceleration, sensor_sites

_EFFECTS = ("acc_noise", "ori_noise", "acc_bias", "mount", "site", "jitter")


@dataclass
class Realism:
    acc_noise: float = 0.0      # white noise on free acceleration, std per axis, m/s^2
    ori_noise_deg: float = 0.0  # per-frame random rotation of the sensor, std per axis, degrees
    acc_bias: float = 0.0       # constant bias per sensor in the sensor frame, std per axis, m/s^2
    mount_deg: float = 0.0      # constant sensor-to-bone mounting rotation, std per axis, degrees
    site_cm: float = 0.0        # constant site misplacement on the bone, std per axis, cm
    jitter_ms: float = 0.0      # sample-time jitter per frame and sensor, std, milliseconds
    mount_min_deg: float = 0.0  # mounting rotation about a random axis, angle uniform in [min, max] degrees
    mount_max_deg: float = 0.0  # (0: off; excludes mount_deg)

    def __post_init__(self):
        if self.mount_max_deg and self.mount_deg:
            raise InputError("give either mount (std per axis) or mount_min/mount_max (angle range), not both",
                             field="--noise")
        if self.mount_min_deg > self.mount_max_deg:
            raise InputError(f"mount_min {self.mount_min_deg:g} is above mount_max {self.mount_max_deg:g}",
                             field="--noise")

    def active(self):
        return any(getattr(self, f.name) for f in fields(self))

    def as_dict(self):
        return asdict(self)

    @classmethod
    def parse(cls, spec):
        """'none', a preset name, or 'key=value,...' with keys acc, ori, bias, mount, site, jitter,
        mount_min, mount_max; 'PRESET,key=value,...' starts from a preset."""
        spec = (spec or "none").strip()
        if spec in PRESETS:
            return cls(**PRESETS[spec])
        short = {"acc": "acc_noise", "ori": "ori_noise_deg", "bias": "acc_bias",
                 "mount": "mount_deg", "site": "site_cm", "jitter": "jitter_ms",
                 "mount_min": "mount_min_deg", "mount_max": "mount_max_deg"}
        names = {f.name for f in fields(cls)}
        values = {}
        items = spec.split(",")
        if items[0].strip() in PRESETS:
            values.update(PRESETS[items.pop(0).strip()])
        for item in items:
            key, sep, val = item.partition("=")
            key = short.get(key.strip(), key.strip())
            if not sep or key not in names:
                raise InputError(f"unknown noise setting {item!r}; use a preset ({', '.join(PRESETS)}) "
                                 f"or key=value with keys {', '.join(short)}", field="--noise")
            try:
                values[key] = float(val)
            except ValueError:
                raise InputError(f"noise value {val!r} is not a number", field=key) from None
            if not np.isfinite(values[key]) or values[key] < 0:
                raise InputError(f"noise value {val!r} must be a finite number >= 0", field=key)
        return cls(**values)


PRESETS = {
    "none": {},
    "light": dict(acc_noise=0.05, ori_noise_deg=0.5, acc_bias=0.05, mount_deg=3, site_cm=1, jitter_ms=1),
    "realistic": dict(acc_noise=0.15, ori_noise_deg=1.0, acc_bias=0.2, mount_deg=8, site_cm=3, jitter_ms=3),
    # a session as performed: realistic sensors strapped on 10-20 degrees off; meant to be calibrated
    # (`evaluate --noise field` calibrates unless --no-calibrate)
    "field": dict(acc_noise=0.15, ori_noise_deg=1.0, acc_bias=0.2, mount_min_deg=10, mount_max_deg=20,
                  site_cm=3, jitter_ms=3),
}
CALIBRATED_PRESETS = ("field",)


def effect_rngs(rng):
    base = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    return dict(zip(_EFFECTS, base.spawn(len(_EFFECTS))))


def _small_rotations(gen, std_deg, shape):
    return R.axis_angle_to_matrix(gen.normal(scale=np.radians(std_deg), size=shape + (3,)))


def mounting_rotations(gen, realism, n):
    """(n,3,3) constant sensor-to-bone offsets of `realism` (the bone's orientation times this is the
    sensor's), from the effect's own generator."""
    if realism.mount_max_deg:
        axis = gen.normal(size=(n, 3))
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        angle = np.radians(gen.uniform(realism.mount_min_deg, realism.mount_max_deg, size=(n, 1)))
        return R.axis_angle_to_matrix(axis * angle)
    return _small_rotations(gen, realism.mount_deg, (n,))


def _jitter(ori, acc, gen, std_frames):
    """Resample each sensor at t + delta (delta ~ N(0, std) frames): acc linearly, ori by slerp."""
    T, S = acc.shape[:2]
    tt = np.clip(np.arange(T)[:, None] + gen.normal(scale=std_frames, size=(T, S)), 0, T - 1)
    i0 = np.minimum(np.floor(tt).astype(int), max(T - 2, 0))
    i1 = np.minimum(i0 + 1, T - 1)
    w = tt - i0
    s = np.arange(S)[None, :]
    acc = (1 - w)[..., None] * acc[i0, s] + w[..., None] * acc[i1, s]
    q = R.matrix_to_quat(ori)
    ori = R.quat_to_matrix(R.slerp(q[i0, s], q[i1, s], w))
    return ori, acc


def apply_realism(global_rots, positions, fps, realism, rng=None, offsets=REST_OFFSETS):
    g = effect_rngs(rng)
    S = len(IMU_JOINTS)
    T = global_rots.shape[0]
    misplace = g["site"].normal(scale=realism.site_cm / 100.0, size=(S, 3)) if realism.site_cm else None
    acc = free_acceleration(sensor_sites(global_rots, positions, offsets, extra=misplace), fps)
    ori = global_rots[:, list(IMU_JOINTS)].copy()
    if realism.jitter_ms and T >= 2:
        ori, acc = _jitter(ori, acc, g["jitter"], realism.jitter_ms / 1000.0 * fps)
    if realism.mount_deg or realism.mount_max_deg:
        ori = ori @ mounting_rotations(g["mount"], realism, S)[None]
    if realism.ori_noise_deg:
        ori = ori @ _small_rotations(g["ori_noise"], realism.ori_noise_deg, (T, S))
    if realism.acc_bias:
        bias = g["acc_bias"].normal(scale=realism.acc_bias, size=(S, 3))
        acc = acc + np.einsum("tsij,sj->tsi", ori, bias)
    if realism.acc_noise:
        acc = acc + g["acc_noise"].normal(scale=realism.acc_noise, size=acc.shape)
    return ori, acc


def wants_calibration(spec):
    """Does a --noise spec name a preset that is meant to be calibrated (CALIBRATED_PRESETS)?"""
    return (spec or "").split(",")[0].strip() in CALIBRATED_PRESETS
