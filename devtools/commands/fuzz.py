"""Long fuzzing run of every parser and decoder (coverage-guided mutation, no extra packages).

  python -m gaip_blender fuzz [--target NAME|all] [--seconds S] [--seed N] [--save-dir DIR]

Per target: start from its seed inputs (devtools/fuzz_targets.py), mutate a corpus entry,
run the reader on it under a sys.settrace line tracer limited to gaip_blender/, and keep the input in
the corpus when it reached a line no earlier input reached (coverage guidance, as libFuzzer/atheris
do with edges). A finding is an exception that is not a documented GaipError, a GaipError without a
message, a broken invariant (fuzz_targets.Finding), or an input that took over --slow seconds. The
smallest input of each distinct finding (exception type + innermost product frame) is saved as
DIR/<target>/<sha1>.<ext> with a .txt beside it; tests/core/test_fuzz_regressions.py replays every
saved input, so a finding stays a failing test until the reader is fixed.
Prints per target: iterations, executions/s, corpus size, lines covered (of the lines of the product
files the target reached), findings; then totals. Exit status 1 if anything was found.
"""
import hashlib
import random
import resource
import sys
import tempfile
import time
from pathlib import Path

from ..fuzz_targets import FINDINGS_DIR, ROOT, TARGETS, apply_mutations, random_ops, seeds

MAX_LEN = 1 << 16
MAX_CORPUS = 400


def add_arguments(parser):
    parser.add_argument("--target", default="all", help=f"one of {', '.join(TARGETS)}, or all (default)")
    parser.add_argument("--seconds", type=float, default=30.0, help="seconds per target (default 30)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the mutations (default 0)")
    parser.add_argument("--save-dir", type=Path, default=FINDINGS_DIR,
                        help="where findings are saved as regression fixtures (default tests/fixtures/fuzz)")
    parser.add_argument("--no-save", action="store_true", help="report findings without saving them")
    parser.add_argument("--no-coverage", action="store_true", help="plain random mutation, no tracer (faster)")
    parser.add_argument("--slow", type=float, default=2.0, help="an input slower than this is a finding (s)")


class LineTracer:
    """Lines executed in product files (gaip_blender/, this fuzzer excluded) while active."""

    def __init__(self):
        self.prefix = str(ROOT / "gaip_blender") + "/"
        self.skip = {str(Path(__file__).resolve()), str(Path(__file__).with_name("fuzz_targets.py").resolve())}
        self.hits = set()
        self._wanted = {}

    def _want(self, filename):
        w = self._wanted.get(filename)
        if w is None:
            w = self._wanted[filename] = filename.startswith(self.prefix) and filename not in self.skip
        return w

    def _global(self, frame, event, arg):
        return self._local if self._want(frame.f_code.co_filename) else None

    def _local(self, frame, event, arg):
        if event == "line":
            self.hits.add((frame.f_code.co_filename, frame.f_lineno))
        return self._local

    def run(self, fn):
        self.hits = set()
        sys.settrace(self._global)
        try:
            return fn()
        finally:
            sys.settrace(None)


def executable_lines(filename):
    """Line numbers of every code object of a source file (what a line tracer can ever report)."""
    try:
        code = compile(Path(filename).read_text(encoding="utf-8"), filename, "exec")
    except (OSError, SyntaxError, UnicodeDecodeError):
        return set()
    out, stack = set(), [code]
    while stack:
        c = stack.pop()
        out.update(line for _, _, line in c.co_lines() if line is not None)
        stack.extend(k for k in c.co_consts if hasattr(k, "co_lines"))
    return out


def fuzz_target(name, seconds, rng, workdir, trace=True, slow=2.0):
    target = TARGETS[name]
    corpus = list(seeds(name))
    tracer = LineTracer() if trace else None
    covered = set()
    findings = {}  # signature -> (data, message)
    iterations = 0

    def execute(data):
        t0 = time.perf_counter()
        if tracer is None:
            res = target.check(data, workdir)
            new = set()
        else:
            res = tracer.run(lambda: target.check(data, workdir))
            new = tracer.hits - covered
            covered.update(tracer.hits)
        dt = time.perf_counter() - t0
        if res is None and dt > slow:
            res = (f"slow input ({dt:.1f} s)", f"took {dt:.2f} s (limit {slow} s)")
        if res is not None:
            sig, msg = res
            if sig not in findings or len(data) < len(findings[sig][0]):
                findings[sig] = (data, msg)
        return bool(new)

    for s in corpus:
        execute(s)
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        parent = corpus[rng.randrange(len(corpus))]
        data = apply_mutations(parent, random_ops(rng), target.text, corpus)[:MAX_LEN]
        if target.fix is not None and rng.random() < 0.7:
            data = target.fix(data)
        iterations += 1
        if execute(data) and len(corpus) < MAX_CORPUS:
            corpus.append(data)
    elapsed = time.perf_counter() - start
    total = set()
    for f in {f for f, _ in covered}:
        total.update((f, line) for line in executable_lines(f))
    return {"target": name, "iterations": iterations, "seconds": elapsed, "corpus": len(corpus),
            "covered": len(covered & total) if trace else None, "coverable": len(total) if trace else None,
            "files": len({f for f, _ in covered}), "findings": findings}


def save_finding(save_dir, name, data, sig, msg):
    folder = Path(save_dir) / name
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{hashlib.sha1(data).hexdigest()[:12]}{TARGETS[name].suffix}"
    path.write_bytes(data)
    path.with_name(path.name + ".txt").write_text(f"target: {name}\nsignature: {sig}\nmessage: {msg}\n",
                                                  encoding="utf-8")
    return path


def run(args):
    names = list(TARGETS) if args.target == "all" else [args.target]
    unknown = [n for n in names if n not in TARGETS]
    if unknown:
        print(f"error: unknown target {unknown[0]!r}; targets: {', '.join(TARGETS)}", file=sys.stderr)
        return 2
    rng = random.Random(args.seed)
    total_iter, total_found = 0, 0
    print(f"fuzzing {len(names)} target(s), {args.seconds:g} s each, seed {args.seed}, "
          f"{'line coverage guided' if not args.no_coverage else 'unguided'}", flush=True)
    with tempfile.TemporaryDirectory(prefix="gaip-fuzz-") as tmp:
        for name in names:
            r = fuzz_target(name, args.seconds, rng, Path(tmp), trace=not args.no_coverage, slow=args.slow)
            total_iter += r["iterations"]
            total_found += len(r["findings"])
            cov = (f", lines {r['covered']}/{r['coverable']} ({100 * r['covered'] / max(1, r['coverable']):.0f} %) "
                   f"in {r['files']} files" if r["covered"] is not None else "")
            print(f"{name:16s} {r['iterations']:7d} iterations ({r['iterations'] / max(r['seconds'], 1e-9):6.0f}/s), "
                  f"corpus {r['corpus']}{cov}, findings {len(r['findings'])}", flush=True)
            for sig, (data, msg) in sorted(r["findings"].items()):
                where = ""
                if not args.no_save:
                    where = f" -> {save_finding(args.save_dir, name, data, sig, msg)}"
                print(f"    FINDING {sig}: {msg[:160]} ({len(data)} bytes){where}", flush=True)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"total: {total_iter} iterations, {total_found} distinct findings, peak memory {peak:.0f} MB")
    return 1 if total_found else 0
