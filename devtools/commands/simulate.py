"""Stream a take's six sensors over pseudo-terminals, byte-exact in a device protocol, in real time.

  python -m gaip_blender simulate TAKE --protocol witmotion|gaip|hipnuc [--rate 60] [--drop P] [--garbage P]

TAKE: a .gtake take (or any IMU file gaip_blender.importers reads: .pkl, .mvnx, .csv) with
calibrated orientations, or a corpus clip .npz with `ori` (T,6,3,3) and `acc` (T,6,3).
The simulator hides a random mounting rotation per sensor and a z-up IMU world frame with a random
heading, so the receiving side must calibrate: by default it first plays a heading hold (the pelvis
sensor held with its axes along the model frame) and a T-pose, then the take. Prints one device
path per port (WitMotion: one per sensor; GAIP or HiPNUC: one hub). Ctrl-C stops.
"""
import json
import sys
from pathlib import Path


from gaip_mocap.gaip_blender.devices.protocols import NAMES as PROTOCOLS
from gaip_mocap.gaip_blender.devices.simulator_input import load_motion
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.skeleton import IMU_NAMES


def add_arguments(parser):
    parser.add_argument("take", type=Path, metavar="TAKE", help=".gtake / IMU file / corpus clip .npz")
    parser.add_argument("--protocol", choices=PROTOCOLS, required=True)
    parser.add_argument("--rate", type=float, default=60.0, help="samples per second per sensor (default 60)")
    parser.add_argument("--drop", type=float, default=0.0, metavar="P", help="probability a sample is not sent")
    parser.add_argument("--garbage", type=float, default=0.0, metavar="P",
                        help="probability a sample comes with garbage bytes or a corrupted byte")
    parser.add_argument("--seed", type=int, default=None, help="seed of mounting, heading and noise")
    parser.add_argument("--link-dir", type=Path, default=None,
                        help="also create stable symlinks there (imu0..imu5 or hub0)")
    parser.add_argument("--no-calibration-phase", action="store_true", help="start with the take's motion")
    parser.add_argument("--hold-s", type=float, default=3.0, help="heading hold length (default 3 s)")
    parser.add_argument("--tpose-s", type=float, default=3.0, help="T-pose length (default 3 s)")
    parser.add_argument("--loop", action="store_true", help="repeat forever")
    parser.add_argument("--json", action="store_true", help="print the ports and phases as one JSON line")


def run(args):
    from gaip_mocap.gaip_blender.devices.simulator import Simulator

    for name in ("drop", "garbage"):
        p = getattr(args, name)
        if not 0.0 <= p <= 1.0:
            raise InputError(f"--{name} must be a probability in [0, 1], not {p}")
    if args.rate <= 0:
        raise InputError(f"--rate must be positive, not {args.rate}")
    ori, acc, valid, fps = load_motion(args.take)
    if args.link_dir is not None:
        args.link_dir.mkdir(parents=True, exist_ok=True)
    sim = Simulator(ori, acc, fps=fps, protocol=args.protocol, rate=args.rate, drop=args.drop,
                    garbage=args.garbage, seed=args.seed, calibration_phase=not args.no_calibration_phase,
                    hold_s=args.hold_s, tpose_s=args.tpose_s, loop=args.loop,
                    link_dir=None if args.link_dir is None else str(args.link_dir), valid=valid)
    sim.open()
    try:
        held = ", ".join(IMU_NAMES[i] for i in sim.held)
        if args.json:
            print(json.dumps({"protocol": args.protocol, "rate": args.rate,
                              "ports": [{"label": lab, "path": p} for lab, p in zip(sim.port_labels, sim.paths)],
                              "phases": [{"name": n, "start": a, "end": b} for n, a, b in sim.phases],
                              "held": [IMU_NAMES[i] for i in sim.held]}), flush=True)
        else:
            print(f"{args.protocol} at {args.rate:g} Hz, {len(sim.ports)} port(s):")
            for lab, p in zip(sim.port_labels, sim.paths):
                print(f"  {lab:16s} {p}")
            for n, a, b in sim.phases:
                what = {"hold": f"heading hold ({held} held, axes along the model frame)",
                        "tpose": "T-pose", "motion": f"motion of {args.take.name}"}[n]
                print(f"  {a:6.1f} - {b:6.1f} s  {what}")
            print("streaming; Ctrl-C to stop" + (" (looping)" if args.loop else ""), flush=True)
        sim.start()
        while not sim.wait(0.5):
            pass
        print(f"done: sent {int(sim.samples_sent.sum())} samples, dropped {int(sim.samples_dropped.sum())}, "
              f"{sim.garbage_events} garbage events", file=sys.stderr)
    finally:
        sim.close()
    return 0
