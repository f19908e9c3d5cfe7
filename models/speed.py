"""Inference speed of an exported model (and, for comparison, the PyTorch reference design).

    python -m models.speed --onnx models/gaip.onnx [--torch-config models/configs/paper.json]

Prints ONNX Runtime (1 thread) online latency of one 26-frame window (p50/p99 over --runs) and offline
frames/s on one 3600-frame sequence; with --torch-config, PyTorch offline frames/s of that
(untrained) config on the same sequence, 1 thread: the "PyTorch reference" for the 10x target.
"""
import argparse
import sys
import time

import numpy as np
import torch

from .onnx_run import ort_session, ort_speed, random_inputs  # noqa: F401


def torch_speed(config_path, offline_frames=3600):
    import json
    from .inference_graph import InferenceGraph
    from .regressor import build_model
    torch.set_num_threads(1)
    cfg = json.load(open(config_path))
    graph = InferenceGraph(build_model(cfg["model"])).eval()
    ori, acc = random_inputs(np.random.default_rng(0), 1, offline_frames)
    ori, acc = torch.from_numpy(ori), torch.from_numpy(acc)
    with torch.no_grad():
        graph(ori[:, :200], acc[:, :200])
        t = time.perf_counter()
        graph(ori, acc)
    return {"torch_offline_fps": offline_frames / (time.perf_counter() - t)}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m models.speed")
    ap.add_argument("--onnx", required=True)
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--torch-config")
    args = ap.parse_args(argv)
    res = ort_speed(args.onnx, args.runs)
    print(f"onnxruntime 1 thread: online 26-frame window p50 {res['online_ms_p50']:.2f} ms, "
          f"p99 {res['online_ms_p99']:.2f} ms; offline {res['offline_fps']:.0f} frames/s")
    if args.torch_config:
        ts = torch_speed(args.torch_config)
        print(f"pytorch 1 thread ({args.torch_config}): offline {ts['torch_offline_fps']:.0f} frames/s; "
              f"onnx/pytorch = {res['offline_fps'] / ts['torch_offline_fps']:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
