"""`python -m gaip_blender <command> ...` (gaip_blender/__main__.py dispatches here).

Each command lives in devtools/commands/<name>.py and defines `add_arguments(parser)` and
`run(args) -> int`. Commands are imported lazily so one broken or heavy command (bpy, onnxruntime)
never slows down or breaks the others.
"""
import argparse
import importlib
import sys

from gaip_mocap.gaip_blender.errors import GaipError

# name -> (module, one-line help). Add a row when you add a command module.
COMMANDS = {
    "synth": ("synth", "synthesise six-IMU takes (with ground truth) from mocap files"),
    "corpus": ("corpus", "build the training corpus cache (numpy shards + manifest)"),
    "retarget-check": ("retarget_check", "print segment-direction / twist figures of the retargeter"),
    "evaluate": ("evaluate", "score a model on mocap files or takes"),
    "bake": ("bake", "bake IMU files to Actions in a .blend (runs bpy)"),
    "bench": ("bench", "benchmark the engine and keyframing against their baselines"),
    "simulate": ("simulate", "stream a take over pseudo-terminals in a device protocol"),
    "live-bench": ("live_bench", "latency (arrival -> pose applied) and CPU share of live capture (runs bpy)"),
    "soak": ("soak", "long simulated live session; prints loss, memory and CPU figures"),
    "fuzz": ("fuzz", "long fuzzing run of every parser and decoder"),
}


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="python -m gaip_blender", description="GAIP Mocap command line")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    available = {}
    wanted = argv[0] if argv and not argv[0].startswith("-") else None
    for name, (module, help_text) in COMMANDS.items():
        if wanted is not None and name != wanted:
            sub.add_parser(name, help=help_text)
            continue
        try:
            mod = importlib.import_module(f".commands.{module}", __package__)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.endswith(f"commands.{module}"):
                continue  # not implemented yet
            raise
        p = sub.add_parser(name, help=help_text, description=(mod.__doc__ or help_text))
        mod.add_arguments(p)
        available[name] = mod
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return 2
    if args.command not in available:
        parser.error(f"command {args.command!r} is not available in this build")
    try:
        return int(available[args.command].run(args) or 0)
    except GaipError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
