"""Training data: the corpus cache (docs/dev-interfaces.md, "Corpus cache") or synthetic motion,
turned into per-frame arrays the losses need, and a resumable window sampler.

Per clip (float32): ori (T,6,3,3), acc (T,6,3) as in the cache; rel_rot (T,15,3,3) = R_root^T G_j of
the 15 reduced joints; rel_pos (T,23,3) = R_root^T (p_j - p_root) of the 23 non-root joints; pose and
trans (what models/augment.py rebuilds augmented windows from).
"""
import json
from pathlib import Path

import numpy as np
import torch

from gaip_mocap.gaip_blender import rotations as R
from gaip_mocap.gaip_blender import skeleton as S
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.fk import forward_kinematics

FPS = 60.0


def read_cache(cache, split, mirror=False):
    """Clips of one split. Uses mocap_data.corpus.load_clips when it exists (it also mirrors)."""
    cache = Path(cache)
    try:
        from gaip_mocap.mocap_data.corpus import load_clips
    except ImportError:
        load_clips = None
    if load_clips is not None:
        return load_clips(cache, split, mirror=mirror)
    if mirror:
        raise InputError("mirroring needs mocap_data.corpus.load_clips", path=cache)
    manifest = read_manifest(cache)
    clips = []
    for entry in manifest["clips"]:
        if entry.get("split") != split or entry.get("mirrored"):
            continue
        path = cache / "clips" / f"{entry['id']}.npz"
        with np.load(path) as z:
            clip = {k: z[k] for k in ("ori", "acc", "pose", "trans", "joints")}
        clips.append({**entry, **clip})
    return clips


def read_manifest(cache):
    path = Path(cache) / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError("corpus cache manifest not found", path=path) from None
    except json.JSONDecodeError as e:
        raise InputError(f"not valid JSON: {e.msg}", path=path, line=e.lineno) from None
    if "clips" not in manifest:
        raise InputError("missing key", path=path, field="clips")
    return manifest


def prepare(clip):
    """Cache clip -> dict of the per-frame float32 arrays used in training (see module doc)."""
    pose = np.asarray(clip["pose"], dtype=np.float64)
    glob, _ = forward_kinematics(pose)
    root_t = np.swapaxes(glob[:, 0], -1, -2)
    joints = np.asarray(clip["joints"], dtype=np.float64)
    rel_rot = root_t[:, None] @ glob[:, list(S.REDUCED_JOINTS)]
    rel_pos = np.einsum("tij,tnj->tni", root_t, joints[:, 1:] - joints[:, :1])
    out = {"ori": clip["ori"], "acc": clip["acc"], "rel_rot": rel_rot, "rel_pos": rel_pos,
           "pose": pose}
    if "trans" in clip:
        out["trans"] = clip["trans"]
    out = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in out.items()}
    if not all(np.isfinite(out[k]).all() for k in ("ori", "acc")):
        raise InputError("non-finite sensor data", path=clip.get("file", clip.get("id")))
    out["id"] = clip.get("id", "?")
    return out


class WindowSampler:
    """Windows of `window` frames every `step` frames (plus one flush with each clip's end), shuffled
    per epoch from (seed, epoch); state() / load_state() make it resumable. augment: a
    models.augment.Augment (or None): each window's effects are drawn from (seed, epoch, position).
    workers: processes that build the augmented windows (0: this process), one batch ahead of the caller,
    so the building overlaps the training step. A batch is the same either way, since each window's
    generator depends on its position alone. One augmented batch of 256 x 128 frames takes about 1.3 s on
    one core here: on a GPU that would bound the step rate, and on a CPU it is a share of the step."""

    def __init__(self, clips, window, step, batch, seed, augment=None, workers=0):
        self.clips, self.window, self.batch, self.seed = clips, window, batch, seed
        self.augment = augment
        self._pool, self._ahead = None, None   # _ahead: (the batch being built, the state before it)
        self.workers = int(workers) if augment is not None else 0
        if self.workers > 0:
            self._pool = _window_pool(clips, self.workers)
        self.index = []
        for c, clip in enumerate(clips):
            n = len(clip["ori"])
            if n < window:
                continue
            starts = list(range(0, n - window + 1, step))
            if starts[-1] != n - window:
                starts.append(n - window)
            self.index += [(c, s) for s in starts]
        if not self.index:
            raise InputError(f"no clip has {window} frames; nothing to train on")
        self.epoch, self.pos = 0, 0
        self._perm()

    def _perm(self):
        self.order = np.random.default_rng([self.seed, self.epoch]).permutation(len(self.index))

    def state(self):
        """The position of the next batch next() returns (one being built ahead by the workers included)."""
        if self._ahead is not None:
            return dict(self._ahead[1])
        return {"epoch": self.epoch, "pos": self.pos}

    def load_state(self, st):
        self._ahead = None     # a batch built ahead from the old position is dropped
        self.epoch, self.pos = st["epoch"], st["pos"]
        self._perm()

    def _take(self):
        """(the next batch's windows, its position in its epoch, the sampler's state before it); advances."""
        before = {"epoch": self.epoch, "pos": self.pos}
        if self.pos + self.batch > len(self.order):
            self.epoch, self.pos = self.epoch + 1, 0
            self._perm()
        pick = [self.index[i] for i in self.order[self.pos:self.pos + self.batch]]
        first = self.pos
        self.pos += self.batch
        return pick, first, before

    def next(self):
        if self.augment is None:
            pick, _, _ = self._take()
            return collate(self.clips, pick, self.window)
        if self._pool is None:
            pick, first, _ = self._take()
            return self._stacked([_window_job(job, self.clips) for job in self._jobs(pick, first)])
        # with workers, the next batch is built while the caller trains on this one
        if self._ahead is None:
            self._ahead = self._submit()
        pending, _ = self._ahead
        self._ahead = self._submit()
        return self._stacked(pending.get())

    def _jobs(self, pick, first):
        return [(c, s, self.window, self.augment, self.seed, self.epoch, first + i) for i, (c, s) in enumerate(pick)]

    def _submit(self):
        pick, first, before = self._take()
        jobs = self._jobs(pick, first)
        chunk = max(1, len(jobs) // (4 * self.workers))
        return self._pool.map_async(_window_job, jobs, chunksize=chunk), before

    @staticmethod
    def _stacked(wins):
        return {k: torch.from_numpy(np.stack([w[k] for w in wins])) for k in KEYS}

    def close(self):
        """Stop the worker processes (a no-op without them)."""
        if self._pool is not None:
            self._pool.terminate()
            self._pool, self._ahead = None, None


_POOL_CLIPS = None   # the clips a forked worker reads (inherited, never pickled)


def _window_job(job, clips=None):
    from .augment import augmented_window, window_rng
    c, s, window, augment, seed, epoch, index = job
    clips = _POOL_CLIPS if clips is None else clips
    return augmented_window(clips[c], s, window, augment, window_rng(seed, epoch, index))[0]


def _window_pool(clips, workers):
    """A pool of forked processes that see `clips`: forked, so the corpus is shared, not copied through
    pipes. Made before the model reaches a GPU, which a forked child must not touch."""
    import atexit
    import multiprocessing
    global _POOL_CLIPS
    _POOL_CLIPS = clips
    pool = multiprocessing.get_context("fork").Pool(workers)
    atexit.register(pool.terminate)
    return pool


KEYS = ("ori", "acc", "rel_rot", "rel_pos")


def collate(clips, pick, window):
    return {k: torch.from_numpy(np.stack([clips[c][k][s:s + window] for c, s in pick])) for k in KEYS}


def whole(clip):
    """One clip as a batch of one sequence."""
    return {k: torch.from_numpy(clip[k][None]) for k in KEYS}


# ---------------------------------------------------------------- synthetic motion (tests, dev)

def synthetic_clip(frames, rng, name="synthetic"):
    """Random smooth SMPL motion and its IMU signals, in the corpus cache's clip format."""
    t = np.arange(frames) / FPS
    aa = np.zeros((frames, 24, 3))
    for _ in range(3):
        freq = rng.uniform(0.2, 1.5, size=(1, 24, 3))
        phase = rng.uniform(0, 2 * np.pi, size=(1, 24, 3))
        amp = rng.uniform(0.0, 0.35, size=(1, 24, 3))
        aa += amp * np.sin(2 * np.pi * freq * t[:, None, None] + phase)
    aa[:, 0] = 0.0
    aa[:, 0, 1] = rng.uniform(-np.pi, np.pi) + 0.6 * np.sin(2 * np.pi * 0.1 * t)   # heading turns
    aa[:, 0, 0] += 0.15 * np.sin(2 * np.pi * rng.uniform(0.2, 0.8) * t)
    pose = R.axis_angle_to_matrix(aa)
    trans = np.stack([0.3 * np.sin(0.5 * t), 0.03 * np.sin(3 * t), 0.3 * np.cos(0.4 * t)], -1)
    glob, joints = forward_kinematics(pose, trans)
    ori = glob[:, list(S.IMU_JOINTS)]
    sites = joints[:, list(S.IMU_JOINTS)]
    acc = np.zeros_like(sites)
    n = 2
    acc[n:-n] = (sites[:-2 * n] + sites[2 * n:] - 2 * sites[n:-n]) * FPS ** 2 / n ** 2
    acc[:n], acc[-n:] = acc[n], acc[-n - 1]
    f32 = lambda a: np.asarray(a, dtype=np.float32)  # noqa: E731
    return {"id": name, "source": "synthetic", "subject": "synthetic", "licence": "CC0",
            "frames": frames, "minutes": frames / FPS / 60, "fps": FPS,
            "ori": f32(ori), "acc": f32(acc), "pose": f32(pose), "trans": f32(trans),
            "joints": f32(joints)}


def synthetic_clips(n, frames, seed):
    rng = np.random.default_rng(seed)
    return [synthetic_clip(frames, rng, name=f"synthetic_{seed}_{i}") for i in range(n)]


def write_synthetic_cache(cache, n_train=4, n_val=2, frames=300, seed=0):
    """A corpus cache in the documented format, filled with synthetic motion (tests, dev)."""
    cache = Path(cache)
    (cache / "clips").mkdir(parents=True, exist_ok=True)
    entries = []
    for split, n, s in (("train", n_train, seed), ("val", n_val, seed + 1)):
        for clip in synthetic_clips(n, frames, s):
            np.savez(cache / "clips" / f"{clip['id']}.npz",
                     **{k: clip[k] for k in ("ori", "acc", "pose", "trans", "joints")})
            entries.append({"id": clip["id"], "file": f"synthetic/{clip['id']}", "source": "synthetic",
                            "subject": f"syn{s}", "split": split, "frames": frames,
                            "minutes": frames / FPS / 60, "licence": "CC0", "fps": FPS})
    (cache / "manifest.json").write_text(json.dumps({"version": 1, "clips": entries}, indent=1))
    return cache
