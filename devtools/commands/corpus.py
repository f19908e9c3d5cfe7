"""Build (or update) the training corpus cache from a mocap folder, or print a cache's figures.

  python -m gaip_blender corpus build --root ../shared/data/mocap --out CACHE [--mirror] [--include-deepmimic]
  python -m gaip_blender corpus info CACHE
  python -m gaip_blender corpus pack CACHE --out PACK.npz
  python -m gaip_blender corpus unpack PACK.npz --out CACHE

pack and unpack carry a cache to a machine without the mocap folder (mocap_data.corpus_pack): the pack holds
each clip's pose and root translation (about 34 MB for the whole corpus, against over 200 MB of cache) and
unpacking synthesises the rest again.

Clips whose knees or elbows do not bend about SMPL's axes (the anatomy verdict of `retarget-check`)
are left out of training; the build lists them and the manifest keeps them under "anatomy_excluded".
"""
import os

# One core: set before numpy is imported by this process (the dispatcher imports only this command).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import time  # noqa: E402
from pathlib import Path  # noqa: E402

from gaip_mocap.gaip_blender.errors import GaipError  # noqa: E402


def add_arguments(parser):
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    b = sub.add_parser("build", help="synthesise IMUs for every clip and write CACHE (incremental)")
    b.add_argument("--root", required=True, type=Path, help="mocap folder (e.g. ../shared/data/mocap)")
    b.add_argument("--out", required=True, type=Path, help="cache folder (manifest.json + clips/)")
    b.add_argument("--mirror", action="store_true",
                   help="also store left-right mirrored copies (load_clips(mirror=True) can mirror at load time instead)")
    b.add_argument("--include-deepmimic", action="store_true", help="include the low-fidelity cmu-deepmimic clips")
    b.add_argument("--every", type=int, default=10, help="progress line every N clips (default 10)")
    i = sub.add_parser("info", help="print clips, frames, minutes and subjects per split")
    i.add_argument("cache", type=Path)
    p = sub.add_parser("pack", help="write CACHE's poses and root translations into one compressed file")
    p.add_argument("cache", type=Path)
    p.add_argument("--out", required=True, type=Path, help="the pack (.npz)")
    u = sub.add_parser("unpack", help="rebuild a cache from a pack (into a folder with no cache)")
    u.add_argument("pack", type=Path)
    u.add_argument("--out", required=True, type=Path, help="cache folder to create")


def _print_totals(manifest):
    print(f"{'split':<9} {'clips':>6} {'frames':>9} {'minutes':>8}  subjects")
    for split in ("train", "val", "crosslab"):
        t = manifest["totals"].get(split)
        if t:
            print(f"{split:<9} {t['clips']:>6} {t['frames']:>9} {t['minutes']:>8.2f}  {', '.join(t['subjects'])}")


def _size(folder):
    return sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file())


def run(args):
    from gaip_mocap.mocap_data import corpus
    if args.action == "info":
        manifest = corpus.read_manifest(args.cache)
        manifest["totals"] = corpus.totals(manifest["clips"])
        _print_totals(manifest)
        print(f"{len(manifest.get('skipped', []))} files skipped; code version {manifest.get('code_version')}")
        if manifest.get("anatomy_excluded"):
            print(f"{len(manifest['anatomy_excluded'])} clips left out of training (anatomy)")
        return 0
    if args.action in ("pack", "unpack"):
        from gaip_mocap.mocap_data import corpus_pack
        t0 = time.monotonic()
        if args.action == "pack":
            res = corpus_pack.pack(args.cache, args.out)
            print(f"corpus pack {args.out}: {res['clips']} clips, {res['frames']} frames, {res['bytes'] / 1e6:.1f} MB, "
                  f"in {time.monotonic() - t0:.1f} s; unpacked again, the checked clips differ from the cache by at "
                  f"most {res['max_acc_diff']:.2g} m/s^2 (acc) and {res['max_ori_diff']:.2g} (ori)")
            return 0
        manifest = corpus_pack.unpack(args.pack, args.out)
        print(f"corpus cache {args.out} from {args.pack} in {time.monotonic() - t0:.1f} s "
              f"(built {manifest.get('built')}); {_size(args.out) / 1e6:.1f} MB on disk")
        _print_totals(manifest)
        return 0
    try:
        from gaip_mocap.mocap_data import motion  # noqa: F401
    except ImportError as exc:
        raise GaipError(f"the mocap readers (mocap_data.motion) are not available: {exc}") from None
    t0 = time.monotonic()
    manifest = corpus.build_corpus(args.root, args.out, mirror=args.mirror,
                                   include_deepmimic=args.include_deepmimic, every=max(args.every, 1))
    stats = manifest["_stats"]
    print(f"corpus cache {args.out}: {stats['built']} clips built, {stats['reused']} unchanged, "
          f"{stats['skipped']} skipped, in {time.monotonic() - t0:.1f} s; {_size(args.out) / 1e6:.1f} MB on disk")
    _print_totals(manifest)
    for s in manifest["skipped"]:
        print(f"  skipped {s['file']}: {s['reason']}")
    if manifest["anatomy_excluded"]:
        print(f"{len(manifest['anatomy_excluded'])} clips left out of training because their anatomy fails "
              "(knees must bend about SMPL x, elbows about SMPL y; see `retarget-check`):")
    for s in manifest["anatomy_excluded"]:
        print(f"  left out {s['file']}: {s['reason']} (rest pose: {s['reference']})")
    return 1 if stats["failed"] or not manifest["clips"] else 0
