"""An exported model under onnxruntime, single-threaded as the engine runs it: a session, random inputs
of the model's shapes, and its online latency / offline frames/s (the card's `speed`)."""
import time

import numpy as np


def ort_session(path, threads=1):
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def random_inputs(rng, b, t):
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
    ori = axis_angle_to_matrix(rng.normal(size=(b, t, 6, 3)) * 1.5).astype(np.float32)
    acc = (rng.normal(size=(b, t, 6, 3)) * 5).astype(np.float32)
    return ori, acc


def ort_speed(path, runs=2000, offline_frames=3600):
    sess = ort_session(path, threads=1)
    rng = np.random.default_rng(0)
    ori, acc = random_inputs(rng, 1, 26)
    for _ in range(50):
        sess.run(None, {"ori": ori, "acc": acc})
    lat = []
    for _ in range(runs):
        t = time.perf_counter()
        sess.run(None, {"ori": ori, "acc": acc})
        lat.append(time.perf_counter() - t)
    lat = np.array(lat) * 1e3
    ori, acc = random_inputs(rng, 1, offline_frames)
    sess.run(None, {"ori": ori, "acc": acc})
    t = time.perf_counter()
    reps = 3
    for _ in range(reps):
        sess.run(None, {"ori": ori, "acc": acc})
    fps = reps * offline_frames / (time.perf_counter() - t)
    return {"online_ms_p50": float(np.percentile(lat, 50)), "online_ms_p99": float(np.percentile(lat, 99)),
            "offline_fps": float(fps)}
