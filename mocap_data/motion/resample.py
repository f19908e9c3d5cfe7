"""Resample rotations (slerp) and translations (linear) to a new frame rate."""
import numpy as np

from gaip_mocap.gaip_blender.rotations import matrix_to_quat, quat_to_matrix, slerp


def sample_times(n_frames, fps_in, fps_out):
    """Source-frame positions (float) of the output frames covering the clip."""
    duration = (n_frames - 1) / fps_in
    n_out = int(np.floor(duration * fps_out + 1e-6)) + 1
    return np.arange(n_out) * (fps_in / fps_out)


def resample(rots, trans, fps_in, fps_out):
    """rots (T,J,3,3), trans (T,3) -> same at fps_out."""
    T = rots.shape[0]
    if abs(fps_in - fps_out) < 1e-9 or T == 1:
        return rots.copy(), trans.copy()
    x = sample_times(T, fps_in, fps_out)
    i0 = np.clip(np.floor(x + 1e-9).astype(int), 0, T - 1)
    i1 = np.minimum(i0 + 1, T - 1)
    w = np.clip(x - i0, 0.0, 1.0)
    q = matrix_to_quat(rots)
    qo = slerp(q[i0], q[i1], np.broadcast_to(w[:, None], (len(x), rots.shape[1])))
    exact = w < 1e-9
    out = quat_to_matrix(qo)
    out[exact] = rots[i0[exact]]
    t = trans[i0] * (1 - w)[:, None] + trans[i1] * w[:, None]
    return out, t
