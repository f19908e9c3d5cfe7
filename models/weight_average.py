"""An exponential moving average of a model's weights (Polyak averaging), kept beside training.

The averaged weights are what a run exports when train.ema_decay > 0 (runs/<name>/ema.pt): late in a
fine-tune the raw weights still wander with each batch's noise, and their average sits nearer the
minimum. Integer tensors (none in these models today) are copied, not averaged.
"""
import torch


class WeightAverage:
    def __init__(self, model, decay, state=None):
        if not 0.0 < decay < 1.0:
            raise ValueError(f"ema_decay must lie in (0, 1), got {decay}")
        self.decay = float(decay)
        source = state if state is not None else model.state_dict()
        self.state = {k: t.detach().clone() for k, t in source.items()}

    @torch.no_grad()
    def update(self, model):
        for k, t in model.state_dict().items():
            avg = self.state[k]
            if avg.is_floating_point():
                avg.mul_(self.decay).add_(t.detach(), alpha=1.0 - self.decay)
            else:
                avg.copy_(t)

    def cpu_state(self):
        return {k: t.detach().cpu().clone() for k, t in self.state.items()}
