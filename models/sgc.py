"""The s-GC layer (paper eq. 2-4) with its residual connection.

x (..., v, c) -> per-node Linear(c, K*c) -> out_i = sum_k sum_j Khat_k[i, j] h_k[j] -> out + x, where
Khat_k = D^-1/2 (W_k * A_k + b_k) D^-1/2 (eq. 3-4): A_k the k-th subset mask, W_k a learnable
elementwise weight (initialised to ones), b_k a learnable offset (initialised to zeros), D the fixed
degree of the neighbourhood A + I. The K kernels are laid side by side so that the whole layer is
one MatMul, which exports to ONNX as a standard op.
"""
import torch
from torch import nn

from .skeleton_graphs import Graph


class SGC(nn.Module):
    def __init__(self, graph: Graph, channels: int, uni: bool = False):
        super().__init__()
        masks, d = graph.kernels(uni=uni)
        k, v, _ = masks.shape
        self.num_kernels, self.num_nodes, self.channels = k, v, channels
        self.register_buffer("masks", torch.tensor(masks, dtype=torch.float32))
        self.register_buffer("d", torch.tensor(d, dtype=torch.float32))
        self.weight = nn.Parameter(torch.ones(k, v, v))
        self.offset = nn.Parameter(torch.zeros(k, v, v))
        self.proj = nn.Linear(channels, k * channels)

    def kernel(self):
        """(v, K*v): row i holds Khat_0[i, :], Khat_1[i, :], ..."""
        a = self.weight * self.masks + self.offset
        a = self.d[None, :, None] * a * self.d[None, None, :]
        return a.permute(1, 0, 2).reshape(self.num_nodes, self.num_kernels * self.num_nodes)

    def forward(self, x):
        lead = x.shape[:-2]
        v, c, k = self.num_nodes, self.channels, self.num_kernels
        h = self.proj(x.reshape(-1, v, c)).reshape(-1, v, k, c)
        h = h.permute(0, 2, 1, 3).reshape(-1, k * v, c)  # rows ordered (kernel, node)
        out = torch.matmul(self.kernel(), h)
        return out.reshape(lead + (v, c)) + x
