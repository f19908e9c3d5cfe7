"""Choose the engine's offline chunk geometry for an exported model: speed against fidelity.

    python -m models.chunk_sweep --onnx models/gaip.onnx [--cache cache/corpus] [--limit-deg 0.02]

For each (chunk, context, batch) candidate it prints the engine's offline frames/s on the bench input
(the example take, 3600 frames, 1 thread; best of alternating rounds, so every candidate samples the
same load) and the mean and max joint angle between the chunked and the whole-take solve on that input
and on the validation clips of the corpus cache. It recommends the fastest candidate whose worst
per-take mean stays under --limit-deg (the engine's contract is < 0.1 deg; the default keeps a 5x
margin, because the error depends on the motion). Write the choice into the card with
`python -m models.export ... --inference CHUNK,CONTEXT,BATCH`.
"""
import argparse
import sys
import time

import numpy as np

CANDIDATES = [(2048, 128, 4), (1200, 128, 4), (1200, 96, 4), (900, 128, 4), (900, 96, 4), (900, 64, 4),
              (600, 96, 6), (600, 64, 6), (450, 64, 8)]


def mean_max_deg(a, b):
    from gaip_mocap.gaip_blender.rotations import geodesic_angle
    d = np.degrees(geodesic_angle(a, b))
    return float(d.mean()), float(d.max())


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m models.chunk_sweep", description=__doc__.split("\n")[0])
    ap.add_argument("--onnx", default="models/gaip.onnx")
    ap.add_argument("--cache", default="cache/corpus", help="corpus cache with a val split ('' to skip)")
    ap.add_argument("--limit-deg", type=float, default=0.02)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)

    from gaip_mocap.mocap_data.bench_input import motion_frames
    from gaip_mocap.gaip_blender.engine import Engine
    ori, acc = motion_frames(3600)
    takes = [("bench input", ori, acc)]
    if args.cache:
        from .data import read_cache
        takes += [(c["id"], c["ori"].astype(np.float32), c["acc"].astype(np.float32))
                  for c in read_cache(args.cache, "val") if len(c["ori"]) > 600]
    whole = Engine(args.onnx, threads=1, chunk=10 ** 7, context=0)
    refs = [whole.solve_offline(o, a) for _, o, a in takes]
    engines = [Engine(args.onnx, threads=1, chunk=c, context=x, batch=b) for c, x, b in CANDIDATES]
    for e in engines:
        e.solve_offline(ori[:600], acc[:600])
    best = [np.inf] * len(engines)
    for _ in range(args.rounds):
        for k, e in enumerate(engines):
            t = time.perf_counter()
            e.solve_offline(ori, acc)
            best[k] = min(best[k], time.perf_counter() - t)
    print(f"{args.onnx}: {len(takes)} takes ({sum(len(o) for _, o, _ in takes)} frames); fps on the bench input")
    print(f"{'chunk':>6} {'context':>7} {'batch':>5} {'frames/s':>9} {'worst mean deg':>14} {'max deg':>8}")
    ok = []
    for k, (c, x, b) in enumerate(CANDIDATES):
        errs = [mean_max_deg(engines[k].solve_offline(o, a), ref) for (_, o, a), ref in zip(takes, refs)]
        worst_mean, worst_max = max(m for m, _ in errs), max(mx for _, mx in errs)
        fps = 3600 / best[k]
        print(f"{c:>6} {x:>7} {b:>5} {fps:>9,.0f} {worst_mean:>14.4f} {worst_max:>8.2f}")
        if worst_mean < args.limit_deg:
            ok.append((fps, (c, x, b)))
    if not ok:
        print(f"no candidate within {args.limit_deg} deg")
        return 1
    fps, (c, x, b) = max(ok)
    print(f"recommended: --inference {c},{x},{b} ({fps:,.0f} frames/s, worst mean under {args.limit_deg} deg)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
