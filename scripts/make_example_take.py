"""Write examples/cmu94_indian_dance.gtake: the first 10 s of CMU subject 94 trial 13 (Indian dance,
cgspeed Daz-friendly BVH from /work/shared/data/mocap/cmu-daz/indian/13.bvh, 120 fps), cut and then
synthesised to six IMUs at 60 fps by `python -m gaip_blender synth` (clean sensors, ground truth kept).

    python scripts/make_example_take.py [--source BVH] [--seconds 10] [--out examples/...gtake]

Subject 94 is a validation subject of the corpus (mocap_data.corpus.VAL_SUBJECTS): the shipped model
never trained on it. Attribution: examples/ATTRIBUTION.md.
"""
import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SOURCE = Path("/work/shared/data/mocap/cmu-daz/indian/13.bvh")
DEFAULT_OUT = ROOT / "examples" / "cmu94_indian_dance.gtake"


def cut_bvh(src, dst, seconds):
    """Copy the hierarchy and the first `seconds` of motion of a BVH (Frames: line rewritten)."""
    lines = Path(src).read_text(encoding="latin-1").splitlines()
    m = next(i for i, ln in enumerate(lines) if ln.strip() == "MOTION")
    frame_time = float(lines[m + 2].split(":")[1])
    frames = lines[m + 3:]
    keep = min(len(frames), int(round(seconds / frame_time)))
    out = lines[:m + 1] + [f"Frames:\t{keep}", lines[m + 2]] + frames[:keep]
    Path(dst).write_text("\n".join(out) + "\n", encoding="latin-1")
    return keep


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--source", type=Path, default=DEFAULT_SOURCE)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        # keep the corpus layout (cmu-daz/indian/13.bvh) so clip_info names source, subject and licence
        name = "/".join(args.source.parts[-3:])
        (Path(tmp) / name).parent.mkdir(parents=True)
        kept = cut_bvh(args.source, Path(tmp) / name, args.seconds)
        # relative source path, so the take's metadata does not record a temporary folder
        cmd = [sys.executable, "-m", "gaip_blender", "synth", name, "--out", str(args.out.resolve()),
               "--overwrite"]
        env_path = str(ROOT)
        res = subprocess.run(cmd, cwd=tmp, env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"})
        if res.returncode:
            return res.returncode
    print(f"cut {kept} source frames from {args.source}; wrote {args.out} ({args.out.stat().st_size / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
