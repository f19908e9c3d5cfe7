"""Synthesise six-IMU takes (.gtake, with SMPL ground truth) from mocap files or folders.

  python -m gaip_blender synth SOURCE... --out PATH [--skeleton-map JSON] [--seed N] [--noise SPEC]

PATH is a .gtake file when there is exactly one motion file, otherwise a folder that receives one
take per motion file (folder structure of each SOURCE folder kept). The raw quaternion of a
synthesised take is the model-frame sensor orientation and its calibration is the identity.
--noise: none (default), light, realistic, field (realistic, strapped on 10-20 deg off; the take keeps
the identity calibration, so the offsets stay uncorrected), or key=value,... with keys acc (m/s^2),
ori (deg), bias (m/s^2), mount (deg), site (cm), jitter (ms), mount_min / mount_max (deg, an angle
range about a random axis); "PRESET,key=value" starts from a preset.
"""
import sys
import zlib
from pathlib import Path

from gaip_mocap.gaip_blender.errors import GaipError, InputError


def add_arguments(parser):
    parser.add_argument("sources", nargs="+", type=Path, metavar="SOURCE", help="mocap file or folder")
    parser.add_argument("--out", required=True, type=Path, help="output .gtake file or folder")
    parser.add_argument("--skeleton-map", type=Path, default=None, help="JSON joint map for an unknown BVH rig")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sensor realism (default 0)")
    parser.add_argument("--noise", default="none", help="realism preset or key=value list (see above)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing take files")


def plan(sources, out, lister):
    """[(motion file, output take)]; raises InputError on missing sources or an ambiguous --out."""
    jobs = []
    for src in sources:
        if src.is_dir():
            found = sorted(Path(p) for p in lister(src))
            if not found:
                raise InputError("no supported mocap files in this folder", path=src)
            jobs += [(p, p.relative_to(src).with_suffix(".gtake")) for p in found]
        elif src.is_file():
            jobs.append((src, Path(src.name).with_suffix(".gtake")))
        else:
            raise InputError("no such file or folder", path=src)
    if out.suffix == ".gtake":
        if len(jobs) != 1:
            raise InputError(f"{len(jobs)} motion files but --out is a single .gtake; give a folder", path=out)
        return [(jobs[0][0], out)]
    seen, result = set(), []
    for src, rel in jobs:
        target = out / rel
        k = 1
        while target in seen:  # two sources with the same name
            k += 1
            target = out / rel.with_name(f"{rel.stem}_{k}.gtake")
        seen.add(target)
        result.append((src, target))
    return result


def write_take(motion, target, seed, realism, overwrite=False, source_file=None, trim=True):
    """Synthesise and write one take; returns the number of frames.

    trim drops a T-pose/reference frame or jump at either end (as the corpus does), so the take
    holds no acceleration spike that the body never made; metadata["trimmed"] says how many frames.
    """
    from types import SimpleNamespace

    import numpy as np

    from gaip_mocap.mocap_data.corpus import trim_edges
    from gaip_mocap.mocap_data.imu_synth import ACC_N, site_offsets, synthesize
    from gaip_mocap.gaip_blender.rotations import matrix_to_quat
    from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
    from gaip_mocap.gaip_blender.takefile import TakeWriter, identity_calibration
    full = len(motion.local_rots)
    start, stop = trim_edges(motion.local_rots, motion.trans) if trim and full > 1 else (0, full)
    if stop - start < 2:
        raise InputError(f"only {stop - start} usable frames after trimming jumps at the ends",
                         path=source_file or target)
    info = motion
    motion = SimpleNamespace(local_rots=motion.local_rots[start:stop], trans=motion.trans[start:stop], fps=motion.fps)
    ori, acc = synthesize(motion, rng=seed, realism=realism)
    T = len(ori)
    meta = {"generator": "python -m gaip_blender synth", "source_file": str(source_file or ""),
            "name": getattr(info, "name", ""), "source": getattr(info, "source", ""),
            "subject": getattr(info, "subject", ""), "licence": getattr(info, "licence", ""),
            "trimmed": [start, full - stop], "source_first_frame_60fps": start,
            "seed": seed, "noise": realism.as_dict(), "acc_difference_n": ACC_N,
            "site_offsets": site_offsets().tolist()}
    if getattr(info, "anatomy", None) is not None:
        meta["anatomy"] = info.anatomy.as_dict()
    target.parent.mkdir(parents=True, exist_ok=True)
    with TakeWriter(target, motion.fps, IMU_NAMES, calibration=identity_calibration(len(IMU_NAMES)),
                    metadata=meta, ground_truth=True, fsync_interval=0, overwrite=overwrite) as w:
        w.append_many(np.arange(T) / float(motion.fps), matrix_to_quat(ori), acc,
                      gt_pose=motion.local_rots, gt_trans=motion.trans)
    return T


def run(args):
    from gaip_mocap.mocap_data.imu_realism import Realism
    realism = Realism.parse(args.noise)
    try:
        from gaip_mocap.mocap_data.motion import iter_motion_files, load_smpl_motion
    except ImportError as exc:
        raise GaipError(f"the mocap readers (mocap_data.motion) are not available: {exc}") from None
    if args.skeleton_map is not None and not args.skeleton_map.is_file():
        raise InputError("skeleton map not found", path=args.skeleton_map)
    from gaip_mocap.mocap_data.motion.anatomy import motion_warning as anatomy_warning
    jobs = plan(args.sources, args.out, iter_motion_files)
    failed = 0
    for i, (src, target) in enumerate(jobs, 1):
        try:
            if target.exists() and not args.overwrite:
                raise InputError("take already exists (use --overwrite to replace it)", path=target)
            motion = load_smpl_motion(src, skeleton_map=args.skeleton_map, fps=60.0)
            warn = anatomy_warning(motion)
            if warn:
                print(f"[{i}/{len(jobs)}] warning: {src}: {warn}", file=sys.stderr, flush=True)
            # a per-file seed that does not depend on which other files are in the run
            seed = (args.seed * 1_000_003 + zlib.crc32(src.name.encode())) % 2 ** 32
            T = write_take(motion, target, seed, realism, overwrite=args.overwrite, source_file=src)
            print(f"[{i}/{len(jobs)}] {target}: {T} frames ({T / motion.fps:.1f} s)", flush=True)
        except GaipError as exc:
            failed += 1
            print(f"[{i}/{len(jobs)}] error: {exc}", file=sys.stderr, flush=True)
    if failed:
        print(f"{failed} of {len(jobs)} files failed", file=sys.stderr)
    return 1 if failed else 0
