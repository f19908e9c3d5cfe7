"""A tiny model with the exact I/O contract of models/gaip.onnx, exported to ONNX for tests.

ori (B,T,6,3,3), acc (B,T,6,3) -> pose (B,T,24,3,3) SMPL local rotations (ignored joints identity, root =
pelvis sensor), joints (B,T,24,3) root-relative FK positions. Inside: the paper's normalisation
(R_root^T R_i, R_root^T (a_i - a_root)), linear -> 2-layer bidirectional GRU -> linear -> 6D of the 15
reduced joints' root-relative global rotations. Its weights are random (seeded), but its GRU makes the
output depend on past and future frames, so chunking and online windows change results as in the real
model. Tests use the `tiny_model` fixture of tests/onnx_fixture.py; tools call export_tiny_model().
"""
import warnings
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.model_card import write_card
from gaip_mocap.gaip_blender.skeleton import IGNORED_JOINTS, PARENTS, REDUCED_JOINTS, REST_OFFSETS


def build_tiny_module(hidden=16, seed=0):
    import torch

    torch.manual_seed(seed)

    class TinyGaip(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.inp = torch.nn.Linear(72, hidden)
            self.rnn = torch.nn.GRU(hidden, hidden, num_layers=2, batch_first=True, bidirectional=True)
            self.out = torch.nn.Linear(2 * hidden, len(REDUCED_JOINTS) * 6)
            self.register_buffer("offsets", torch.tensor(REST_OFFSETS, dtype=torch.float32))
            self.register_buffer("base6d", torch.tensor([1.0, 0, 0, 0, 1.0, 0]))

        def forward(self, ori, acc):
            b, t = ori.shape[0], ori.shape[1]
            root = ori[:, :, 5:6]  # (B,T,1,3,3)
            rel = root.transpose(-1, -2) @ ori
            a = (root.transpose(-1, -2) @ (acc - acc[:, :, 5:6]).unsqueeze(-1)).squeeze(-1)
            x = torch.cat([rel.reshape(b, t, 54), a.reshape(b, t, 18) / 10.0], dim=-1)
            h, _ = self.rnn(torch.tanh(self.inp(x)))
            d6 = self.base6d + 0.6 * self.out(h).reshape(b, t, len(REDUCED_JOINTS), 6)
            c1 = torch.nn.functional.normalize(d6[..., :3], dim=-1)
            c2 = d6[..., 3:] - (c1 * d6[..., 3:]).sum(-1, keepdim=True) * c1
            c2 = torch.nn.functional.normalize(c2, dim=-1)
            red = torch.stack([c1, c2, torch.cross(c1, c2, dim=-1)], dim=-1)  # (B,T,15,3,3)
            eye = torch.eye(3).expand(b, t, 3, 3)
            glob = [eye] * 24
            for k, j in enumerate(REDUCED_JOINTS):
                glob[j] = red[:, :, k]
            local = []
            for j, p in enumerate(PARENTS):
                if j == 0:
                    local.append(root[:, :, 0])
                elif j in IGNORED_JOINTS:
                    local.append(eye)
                else:
                    local.append(glob[p].transpose(-1, -2) @ glob[j])
            gl, pos = [], []
            for j, p in enumerate(PARENTS):
                if p < 0:
                    gl.append(local[0])
                    pos.append(torch.zeros(b, t, 3))
                else:
                    gl.append(gl[p] @ local[j])
                    pos.append(pos[p] + (gl[p] @ self.offsets[j].reshape(3, 1)).squeeze(-1))
            return torch.stack(local, dim=2), torch.stack(pos, dim=2)

    return TinyGaip().eval()


def export_tiny_model(folder, hidden=16, seed=0, name="tiny"):
    """Export the tiny model to folder/<name>.onnx with a matching card folder/<name>.json."""
    import torch

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    onnx_path = folder / f"{name}.onnx"
    module = build_tiny_module(hidden, seed)
    example = (torch.tensor(random_take(30, seed)[0][None], dtype=torch.float32),
               torch.tensor(random_take(30, seed)[1][None], dtype=torch.float32))
    axes = {"B": 0, "T": 1}
    dyn = {n: {v: k for k, v in axes.items()} for n in ("ori", "acc", "pose", "joints")}
    with warnings.catch_warnings():  # the legacy exporter's deprecation and GRU tracer warnings
        warnings.simplefilter("ignore")
        torch.onnx.export(module, example, str(onnx_path), input_names=["ori", "acc"],
                          output_names=["pose", "joints"], opset_version=17, dynamic_axes=dyn, dynamo=False)
    card_path = onnx_path.with_suffix(".json")
    write_card(onnx_path, card_path, version=f"test-{name}-h{hidden}-s{seed}")
    return onnx_path, card_path


def random_take(num_frames, seed=0):
    """Smooth random six-sensor take: ori (T,6,3,3) float64 rotations, acc (T,6,3) m/s^2."""
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix

    rng = np.random.default_rng(seed)
    t = np.arange(num_frames) / 60.0
    freq = rng.uniform(0.2, 1.5, size=(6, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(6, 3))
    amp = rng.uniform(0.3, 1.2, size=(6, 3))
    aa = amp[None] * np.sin(2 * np.pi * freq[None] * t[:, None, None] + phase[None])
    ori = axis_angle_to_matrix(aa)
    acc = 3.0 * np.cos(2 * np.pi * freq[None] * t[:, None, None] * 1.3 + phase[None])
    return ori, acc


def write_random_take(path, num_frames, seed, fps=60.0):
    """random_take(num_frames, seed) written as a calibrated .gtake at `path` (replaced if it exists)."""
    from gaip_mocap.gaip_blender.rotations import matrix_to_quat
    from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
    from gaip_mocap.gaip_blender.takefile import TakeWriter, identity_calibration

    ori, acc = random_take(num_frames, seed)
    with TakeWriter(path, fps, IMU_NAMES, calibration=identity_calibration(6), overwrite=True) as w:
        w.append_many(np.arange(num_frames) / fps, matrix_to_quat(ori), acc)
    return path
