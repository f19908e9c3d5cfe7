"""The training corpus cache: mocap -> SMPL motion -> six virtual IMUs, one .npz per clip + a manifest.

CACHE/manifest.json  {"version": 1, "clips": [{"id", "file", "source", "subject", "split", "frames",
                      "minutes", "licence", "fps", ...}], ...}
CACHE/clips/<id>.npz float32 ori (T,6,3,3), acc (T,6,3), pose (T,24,3,3) local, trans (T,3),
                     joints (T,24,3) FK positions (world, metres)

Clips whose knees or elbows do not bend about SMPL's axes (mocap_data.motion.anatomy: a wrong rest
pose or twist) are left out of training and listed in the manifest's "anatomy_excluded".

Splits are by subject, never by frame: HDM05 -> "crosslab"; CMU subjects in VAL_SUBJECTS -> "val";
everything else -> "train". VAL_SUBJECTS was chosen among subjects that cannot hide in the
unlabelled cmu-expmap clips (which hold trials of CMU subjects 2, 3, 5, 6 and 7, found by matching
frame counts against cmu-trials.csv): subject 1 (playground) and subject 94 (Indian dance),
about 8 % of the CMU minutes.

HDM05 is cut once more, by actor, for choosing a design honestly: design choices (augmentation, losses,
schedule, checkpoint) may look at the actor in SELECT_SUBJECTS ("crosslab_select"); the other actors
("crosslab_report") only report. Wherever a split name is taken (load_clips, a config's train_split), a
subject id such as "hdm05:bk" selects that subject's clips, and these two names select the halves.
"""
import hashlib
import json
import os
import re
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from gaip_mocap.gaip_blender.errors import GaipError, InputError
from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.gaip_blender.rotations import geodesic_angle
from .imu_synth import ACC_N, synthesize_from_fk
from gaip_mocap.gaip_blender.skeleton import IMU_MIRROR_PERM, MIRROR_PERM, REST_OFFSETS

VERSION = 1
VAL_SUBJECTS = ("cmu:1", "cmu:94")
SELECT_SUBJECTS = ("hdm05:bd",)   # the HDM05 actor design choices may be selected on
SPLITS = ("train", "val", "crosslab")
SPLIT_GROUPS = {"crosslab_select": ("crosslab", True), "crosslab_report": ("crosslab", False)}
ARRAYS = ("ori", "acc", "pose", "trans", "joints")
CMU_LICENCE = ("CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu, NSF EIA-0196217): free for "
               "research and commercial use, not for resale")
REACTIDLE_LICENCE = ("MIT: ReActIdle, Atxa Landa, Lazkano, Rodriguez, Rodriguez-Moreno, Irigoien 2025 "
                     "(github.com/Enekoassets/ReActIdle, (c) 2025 RSAIT)")
HDM05_LICENCE = ("CC BY-SA 3.0: HDM05, Mueller, Roeder, Clausen, Eberhardt, Krueger, Weber, "
                 "Universitaet Bonn 2007")
SKIP_FILES = {"cmu-daz/standard.bvh": "the source's rest skeleton, not a clip"}
_MIRROR = np.array([-1.0, 1.0, 1.0])
# (folder relative to the repository root, file): the code a clip depends on
_CODE_FILES = (("mocap_data", "corpus.py"), ("mocap_data", "imu_synth.py"), ("mocap_data", "imu_kinematics.py"),
               ("gaip_blender", "fk.py"), ("gaip_blender", "skeleton.py"), ("gaip_blender", "rotations.py"))


# ---------------------------------------------------------------- clip identity, subject, split
def clip_id(rel):
    stem = str(Path(rel).with_suffix("")).replace("\\", "/")
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", stem.replace("/", "__"))


def describe(rel, motion=None):
    """(source, subject, licence) of a clip from its path relative to the corpus root."""
    parts = Path(rel).parts
    source = parts[0] if len(parts) > 1 else ""
    name = Path(rel).stem
    subject = None
    if source == "cmu-cc" and len(parts) > 2 and parts[1].isdigit():
        subject = f"cmu:{int(parts[1])}"
    elif source == "cmu-daz" and len(parts) > 2:
        subject = {"salsa": "cmu:60+61", "indian": "cmu:94"}.get(parts[1])
    elif source == "cmu-deepmimic" and len(parts) > 2 and parts[-2].isdigit():
        subject = f"cmu:{int(parts[-2])}"
    elif source == "cmu-expmap":
        subject = "cmu:unlabelled"
    elif source == "hdm05":
        m = re.match(r"HDM_([a-z]+)_", name)
        subject = f"hdm05:{m.group(1)}" if m else None
    elif source == "reactidle":  # NNN_acted / NNN_genuine: NNN is the performer, the same in both folders
        m = re.match(r"(\d+)_", name)
        subject = f"reactidle:{int(m.group(1))}" if m else None
    if subject is None:
        subject = (getattr(motion, "subject", "") or (parts[-2] if len(parts) > 1 else name))
    licence = getattr(motion, "licence", "") or ""
    if not licence or licence == "unknown":
        licence = (CMU_LICENCE if source.startswith("cmu") else HDM05_LICENCE if source == "hdm05"
                   else REACTIDLE_LICENCE if source == "reactidle" else "unknown")
    return source or "user", subject, licence


def in_selection(entry, name):
    """Whether a manifest entry belongs to `name`: a split, a subject id or a SPLIT_GROUPS name."""
    if name in SPLIT_GROUPS:
        split, selected = SPLIT_GROUPS[name]
        return entry.get("split") == split and (entry.get("subject") in SELECT_SUBJECTS) == selected
    if name in SPLITS:   # a split name never matches a subject of that name (a user folder called "val")
        return entry.get("split") == name
    return entry.get("subject") == name


def selected(entries, split):
    """The manifest entries of `split`: a name in_selection takes, a list of them, or None for all."""
    if split is None:
        return list(entries)
    wanted = [split] if isinstance(split, str) else list(split)
    return [e for e in entries if any(in_selection(e, w) for w in wanted)]


def split_of(source, subject):
    if source == "hdm05":
        return "crosslab"
    return "val" if subject in VAL_SUBJECTS else "train"


def code_version():
    """Hash of the code that produces a clip; a change re-synthesises every clip on the next build."""
    here = Path(__file__).resolve().parent
    files = [here.parent / d / f for d, f in _CODE_FILES]
    motion = here / "motion"
    if motion.is_dir():
        files += sorted(p for p in motion.rglob("*") if p.is_file() and p.suffix in (".py", ".json"))
    h = hashlib.sha1()
    for f in files:
        if f.exists():
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:12]


# ---------------------------------------------------------------- one clip
class AnatomyExcluded(InputError):
    """A clip that fails the anatomy verdict; it is left out of training, not counted as a failure."""

    def __init__(self, message, anatomy, reference="", path=None):
        super().__init__(message, path=path)
        self.anatomy, self.reference = anatomy, reference


STEP_LIMIT_DEG = 30.0   # a joint turning more than this in one 60 fps frame (1800 deg/s) is a jump
TRANS_LIMIT_M = 0.15    # the root moving more than this in one frame (9 m/s) is a jump
EDGE_SEARCH = 15        # frames (0.25 s) searched for jumps at each end; later jumps are kept and reported


def joint_steps(local_rots, trans):
    """Per-step (T-1,) largest joint rotation (degrees) and root displacement (m) between frames."""
    ang = np.degrees(geodesic_angle(local_rots[:-1], local_rots[1:]).max(axis=-1))
    return ang, np.linalg.norm(np.diff(trans, axis=0), axis=-1)


def trim_edges(local_rots, trans, search=EDGE_SEARCH):
    """(start, stop) that drop the T-pose/reference frames and jumps some sources have at their ends
    (cmu-daz and cmu-cc start with a T-pose; several cmu-expmap clips start with a rest line)."""
    T = len(local_rots)
    ang, move = joint_steps(local_rots, trans)
    jump = np.flatnonzero((ang > STEP_LIMIT_DEG) | (move > TRANS_LIMIT_M))
    edge = min(search, (T - 1) // 2)  # a short clip splits into a head and a tail half
    head = jump[jump < edge]
    tail = jump[jump >= T - 1 - edge]
    start = int(head.max()) + 1 if len(head) else 0
    tail = tail[tail >= start]
    stop = int(tail.min()) + 1 if len(tail) else T
    return start, stop
def clip_arrays(motion, offsets=REST_OFFSETS):
    """SmplMotion -> dict of float32 arrays (the cache's per-clip content)."""
    glob, pos = forward_kinematics(motion.local_rots, motion.trans, offsets=offsets)
    ori, acc = synthesize_from_fk(glob, pos, motion.fps, offsets=offsets)
    out = dict(ori=ori, acc=acc, pose=motion.local_rots, trans=motion.trans, joints=pos)
    return {k: np.asarray(v, dtype=np.float32) for k, v in out.items()}


def mirror_clip(clip, offsets=REST_OFFSETS):
    """Left-right mirror image (x -> -x) of a clip dict; joints and sensors swap sides.

    Rotations R -> M R M with M = diag(-1,1,1); positions, accelerations negate x. The translation is
    mirrored so that the pelvis (REST_OFFSETS[0] + trans) is mirrored. The result is the mirrored
    motion on the mirrored skeleton: SMPL's neutral offsets are slightly asymmetric (a few mm), so
    FK(mirrored pose) differs from the mirrored `joints` by that much.
    """
    out = {k: v for k, v in clip.items() if k not in ARRAYS}
    M = _MIRROR

    def rot(r):
        return r * M[:, None] * M[None, :]  # M R M elementwise: entry (i,j) times m_i m_j

    if "ori" in clip:
        out["ori"] = rot(clip["ori"][:, IMU_MIRROR_PERM])
    if "acc" in clip:
        out["acc"] = clip["acc"][:, IMU_MIRROR_PERM] * M
    if "pose" in clip:
        out["pose"] = rot(clip["pose"][:, MIRROR_PERM])
    if "joints" in clip:
        out["joints"] = clip["joints"][:, MIRROR_PERM] * M
    if "trans" in clip:
        root = np.asarray(offsets[0], dtype=np.float64)
        t = clip["trans"]
        out["trans"] = ((t + root) * M - root).astype(t.dtype)
    out["mirrored"] = not clip.get("mirrored", False)
    if "id" in clip:
        cid = clip["id"]
        out["id"] = cid[:-len("__mirror")] if cid.endswith("__mirror") else cid + "__mirror"
    return out


# ---------------------------------------------------------------- cache I/O
def read_manifest(cache):
    path = Path(cache) / "manifest.json"
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("no corpus cache here (manifest.json missing); run `corpus build`", path=path) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"unreadable manifest: {exc}", path=path) from None
    if not isinstance(manifest, dict) or manifest.get("version") != VERSION or "clips" not in manifest:
        raise InputError(f"unsupported corpus manifest (version {manifest.get('version') if isinstance(manifest, dict) else '?'})",
                         path=path, field="version")
    return manifest


def load_clip(cache, entry):
    path = Path(cache) / "clips" / f"{entry['id']}.npz"
    try:
        with np.load(path) as z:
            arrays = {k: z[k] for k in ARRAYS}
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"unreadable clip: {exc}", path=path) from None
    meta = {k: entry[k] for k in ("id", "file", "source", "subject", "split", "fps", "licence") if k in entry}
    return {**meta, "mirrored": bool(entry.get("mirrored", False)), **arrays}


def load_clips(cache, split=None, mirror=False):
    """Clips of a split ("train"/"val"/"crosslab", a subject id, a SPLIT_GROUPS name, a list of
    these, or None for all) as dicts.

    mirror=True adds the mirror image of every clip (doubling the data); clips stored mirrored by
    `corpus build --mirror` are used instead of mirroring again.
    """
    entries = selected(read_manifest(cache)["clips"], split)
    if not mirror:
        entries = [e for e in entries if not e.get("mirrored")]
    clips = [load_clip(cache, e) for e in entries]
    if mirror:
        have = {c["id"] for c in clips}
        clips += [mirror_clip(c) for c in clips if not c["mirrored"] and c["id"] + "__mirror" not in have]
    return clips


def write_manifest(cache, manifest):
    """CACHE/manifest.json, replaced whole (a reader never sees half of it)."""
    tmp = Path(cache) / "manifest.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=1), encoding="utf-8")
    os.replace(tmp, Path(cache) / "manifest.json")


def _save_npz(path, arrays):
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


# ---------------------------------------------------------------- build
class Progress:
    """A line every `every` clips or `seconds`, with elapsed time and ETA, to a stream."""

    def __init__(self, total, stream=None, every=10, seconds=5.0):
        self.total, self.stream, self.every, self.seconds = total, stream or sys.stderr, every, seconds
        self.t0 = self.last = time.monotonic()

    def step(self, done, label, work_done=None, work_total=None):
        now = time.monotonic()
        if done != self.total and done % self.every and now - self.last < self.seconds:
            return
        self.last = now
        elapsed = now - self.t0
        frac = (work_done / work_total) if work_total else done / max(self.total, 1)
        eta = elapsed / frac - elapsed if frac > 0 else float("nan")
        print(f"[{done:4d}/{self.total}] {elapsed:6.1f} s elapsed, ETA {eta:5.0f} s  {label}",
              file=self.stream, flush=True)


def build_corpus(root, out, mirror=False, include_deepmimic=False, loader=None, lister=None,
                 stream=None, every=10):
    """Build or update CACHE `out` from the mocap tree `root`. Returns the manifest dict.

    loader(path) -> SmplMotion at 60 fps and lister(root) -> paths default to mocap_data.motion.
    Unchanged clips (same source size, mtime and code version) are kept without re-synthesis.
    """
    if loader is None or lister is None:
        from .motion import iter_motion_files, load_smpl_motion
        loader = loader or (lambda p: load_smpl_motion(p, fps=60.0))
        # every clip, DeepMimic included: the filter below keeps cmu-deepmimic out unless asked
        lister = lister or (lambda r: iter_motion_files(r, deepmimic=True))
    root, out = Path(root), Path(out)
    if not root.is_dir():
        raise InputError("corpus root is not a folder", path=root)
    (out / "clips").mkdir(parents=True, exist_ok=True)
    stream = stream or sys.stderr
    try:
        old = {e["id"]: e for e in read_manifest(out)["clips"]}
    except InputError:
        old = {}
    version = code_version()
    files, skipped = [], []
    for path in sorted(Path(p) for p in lister(root)):
        rel = path.relative_to(root).as_posix()
        if rel in SKIP_FILES:
            skipped.append({"file": rel, "reason": SKIP_FILES[rel]})
        elif rel.startswith("cmu-deepmimic/") and not include_deepmimic:
            continue
        else:
            files.append((path, rel))
    sizes = [p.stat().st_size for p, _ in files]
    progress = Progress(len(files), stream, every=every)
    clips, work, built, reused, failures, excluded = [], 0, 0, 0, 0, []
    for i, ((path, rel), size) in enumerate(zip(files, sizes), 1):
        cid = clip_id(rel)
        st = path.stat()
        prev = old.get(cid)
        fresh = (prev is not None and prev.get("src_size") == st.st_size and prev.get("src_mtime_ns") == st.st_mtime_ns
                 and prev.get("code_version") == version and (out / "clips" / f"{cid}.npz").exists()
                 and (not mirror or (out / "clips" / f"{cid}__mirror.npz").exists()))
        if fresh:
            entry = dict(prev)
            entry["split"] = split_of(entry["source"], entry["subject"])  # VAL_SUBJECTS may have changed
            reused += 1
        else:
            try:
                entry = _build_one(path, rel, cid, out, loader, mirror, st, version)
                built += 1
            except AnatomyExcluded as exc:
                excluded.append({"file": rel, "reason": exc.anatomy.reason(), "reference": exc.reference,
                                 "anatomy": exc.anatomy.as_dict()})
                print(f"left out of training {rel}: {exc}", file=stream, flush=True)
                entry = None
            except Exception as exc:  # one bad clip must not stop a corpus build
                failures += not isinstance(exc, GaipError)
                reason = str(exc) if isinstance(exc, GaipError) else f"{type(exc).__name__}: {exc}"
                skipped.append({"file": rel, "reason": reason})
                print(f"skipped {rel}: {reason}", file=stream, flush=True)
                entry = None
        if entry is not None:
            clips.append(entry)
            if mirror:
                clips.append({**entry, "id": cid + "__mirror", "mirrored": True, "mirror_of": cid})
        work += size
        progress.step(i, rel, work, sum(sizes))
    keep = {c["id"] for c in clips}
    for stale in (out / "clips").glob("*.npz"):
        if stale.stem not in keep:
            stale.unlink()
    manifest = {"version": VERSION, "code_version": version, "root": str(root.resolve()), "val_subjects": list(VAL_SUBJECTS),
                "mirror": bool(mirror), "include_deepmimic": bool(include_deepmimic),
                "built": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "clips": clips, "skipped": skipped,
                "anatomy_excluded": excluded, "totals": totals(clips)}
    write_manifest(out, manifest)
    manifest["_stats"] = {"built": built, "reused": reused, "failed": failures, "skipped": len(skipped)}
    return manifest


def _build_one(path, rel, cid, out, loader, mirror, st, version):
    motion = loader(path)
    anatomy = getattr(motion, "anatomy", None)  # set by load_smpl_motion; test loaders may not judge
    if anatomy is not None and not anatomy.ok:
        from .motion.anatomy import motion_warning
        raise AnatomyExcluded(motion_warning(motion), anatomy, getattr(motion, "reference", ""), path=path)
    if abs(float(motion.fps) - 60.0) > 1e-6:
        raise InputError(f"loader returned {motion.fps} fps, the cache is 60 fps", path=path)
    local, trans = np.asarray(motion.local_rots), np.asarray(motion.trans)
    start, stop = trim_edges(local, trans) if len(local) > 1 else (0, len(local))
    T = stop - start
    if T < 2 * ACC_N + 1:
        raise InputError(f"only {T} usable frames (need {2 * ACC_N + 1})", path=path)
    arrays = clip_arrays(SimpleNamespace(local_rots=local[start:stop], trans=trans[start:stop], fps=60.0))
    bad = [k for k, v in arrays.items() if not np.isfinite(v).all()]
    if bad:
        raise InputError("non-finite values after synthesis", path=path, field=bad[0])
    _save_npz(out / "clips" / f"{cid}.npz", arrays)
    if mirror:
        mirrored = mirror_clip(arrays)
        _save_npz(out / "clips" / f"{cid}__mirror.npz", {k: mirrored[k] for k in ARRAYS})
    source, subject, licence = describe(rel, motion)
    steps = joint_steps(local[start:stop], trans[start:stop])[0]
    return {"id": cid, "file": rel, "source": source, "subject": subject, "split": split_of(source, subject),
            "frames": T, "minutes": round(T / 60.0 / 60.0, 4), "licence": licence, "fps": 60.0,
            "trimmed": [start, len(local) - stop], "max_step_deg": round(float(steps.max(initial=0)), 1),
            "max_acc": round(float(np.linalg.norm(arrays["acc"], axis=-1).max()), 1),
            "name": getattr(motion, "name", "") or Path(rel).stem,
            "src_size": st.st_size, "src_mtime_ns": st.st_mtime_ns, "code_version": version}


def totals(clips):
    """{split: {"clips", "frames", "minutes", "subjects"}} over manifest entries."""
    out = {}
    for c in clips:
        t = out.setdefault(c["split"], {"clips": 0, "frames": 0, "minutes": 0.0, "subjects": set()})
        t["clips"] += 1
        t["frames"] += c["frames"]
        t["minutes"] += c["frames"] / 3600.0
        t["subjects"].add(c["subject"])
    for t in out.values():
        t["minutes"] = round(t["minutes"], 2)
        t["subjects"] = sorted(t["subjects"])
    return out
