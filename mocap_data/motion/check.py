"""Geometric check of the retargeter on one clip: segment directions, left/right, twist.

Everything is measured on output frames that coincide in time with a source frame (every other
frame of a 120 fps source; within 5 % of a source frame, so a header's rounded Frame Time such as
0.033333 still lines frames up), comparing SMPL FK (neutral offsets) after resampling to 60 fps with
the source's own FK, both in SMPL axes. An empty array means nothing was compared.
"""
import numpy as np

from gaip_mocap.gaip_blender.fk import forward_kinematics
from .anatomy import HINGES, Anatomy, hinge_cosines, judge_values
from .framerate import true_fps
from .geometry import angle_between, signed_angle
from .resample import resample

SEGMENTS = {
    "upper_arm": ((16, 18), (17, 19)),
    "forearm": ((18, 20), (19, 21)),
    "thigh": ((1, 4), (2, 5)),
    "shin": ((4, 7), (5, 8)),
    "spine": (("spine", 12),),
    "trunk": (("hips", 12),),
    "neck": ((12, 15),),
}
PAIRS = ((1, 2), (4, 5), (7, 8), (16, 17), (18, 19), (20, 21))
# twist: (SMPL joint whose global frame carries it, SMPL joint whose driver gives the source frame,
# bone a, bone b)
TWISTS = {"forearm": ((18, 18, 18, 20), (19, 19, 19, 21)), "lower_leg": ((4, 4, 4, 7), (5, 5, 5, 8))}
SAME_FRAME = 0.05   # an output frame this close (in source frames) to a source frame is compared with it


def _point(pos, j, idx=None):
    if j == "spine":  # the lowest spine joint the source has (SMPL: spine1)
        if idx is None:
            return pos[:, 3]
        low = next((idx[k] for k in (3, 6, 9) if idx[k] is not None), None)
        j = "hips" if low is None else low
        if low is not None:
            return pos[:, low]
    if j == "hips":
        a, b = (1, 2) if idx is None else (idx[1], idx[2])
        return 0.5 * (pos[:, a] + pos[:, b])
    return pos[:, j if idx is None else idx[j]]


def check_motion(src, smap, fps=60.0):
    """src: SourceMotion with the true fps set. Returns dict of per-frame arrays (degrees, counts)."""
    from .retarget import retarget
    res = retarget(src, smap, keep=True)
    local, trans = resample(res.local_rots, res.trans, src.fps, fps)
    g_out, p_out = forward_kinematics(local, trans)
    x = np.arange(local.shape[0]) * (src.fps / fps)
    hit = np.abs(x - np.round(x)) < SAME_FRAME
    si = np.round(x[hit]).astype(int)
    g_out, p_out = g_out[hit], p_out[hit]
    g_src, p_src = res.src_glob[si], res.src_pos[si]
    idx = res.smpl_index
    out = {"frames": int(hit.sum()), "reference": res.reference, "ref_imu_max_deg": res.ref_imu_max_deg}
    for name, segs in SEGMENTS.items():
        errs = []
        for a, b in segs:
            d_out = _point(p_out, b) - _point(p_out, a)
            d_src = _point(p_src, b, idx) - _point(p_src, a, idx)
            errs.append(np.degrees(angle_between(d_out, d_src)))
        out[f"dir_{name}"] = np.concatenate(errs)
    # anatomy, independent of the source's conventions (mocap_data.motion.anatomy)
    for name in HINGES:
        out[f"hinge_{name}"] = hinge_cosines(local[hit], name)
    out["anatomy"] = Anatomy(tuple(judge_values(n, out[f"hinge_{n}"]) for n in HINGES))
    swaps = 0
    for l, r in PAIRS:
        s_src = p_src[:, idx[l]] - p_src[:, idx[r]]
        s_out = p_out[:, l] - p_out[:, r]
        # a real swap shows where the pair is well apart; wrists 5 cm apart may cross legitimately
        # because SMPL's limbs are not the source's length
        big = np.linalg.norm(s_src, axis=-1) > (0.10 if l in (1, 16) else 0.15)
        swaps += int(np.sum((np.sum(s_src * s_out, -1) < 0) & big))
    out["swaps"] = swaps
    for name, specs in TWISTS.items():
        errs, ranges = [], []
        for jo, js, a, b in specs:
            if res.drivers.get(js) is None:
                continue
            axis = p_src[:, idx[b]] - p_src[:, idx[a]]
            ax0 = axis[0] / np.linalg.norm(axis[0])
            p0 = np.cross(ax0, [0.0, 1.0, 0.0] if abs(ax0[1]) < 0.9 else [1.0, 0.0, 0.0])
            fs, fo = g_src[:, res.drivers[js]], g_out[:, jo]
            ps = fs @ (fs[0].T @ p0)
            po = fo @ (fo[0].T @ p0)
            errs.append(np.degrees(np.abs(signed_angle(ps, po, axis))))
            ranges.append(np.degrees(np.abs(signed_angle(np.broadcast_to(p0, ps.shape), ps, axis))))
        out[f"twist_{name}"] = np.concatenate(errs) if errs else np.zeros(0)
        out[f"twist_range_{name}"] = np.concatenate(ranges) if ranges else np.zeros(0)
    return out


def check_file(path, skeleton_map=None, fps=60.0):
    from . import read_source, detect_map, load_map
    src = read_source(path)
    src.fps = true_fps(path, src.fps)
    smap = load_map(skeleton_map) if skeleton_map is not None else detect_map(src.names, path, src.parents)
    return check_motion(src, smap, fps)
