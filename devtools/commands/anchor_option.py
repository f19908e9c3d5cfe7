"""--anchor STRENGTH, shared by the commands that run the engine (evaluate, bake, model_report)."""
import argparse

from gaip_mocap.gaip_blender.sensor_anchor import DEFAULT_STRENGTH, check_strength


def anchor_strength(text):
    """argparse type of --anchor: a number in 0..1."""
    try:
        return check_strength(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a sensor anchoring strength in 0..1 (0: off), got {text!r}") from None


def add_anchor_argument(parser, default=None):
    parser.add_argument("--anchor", type=anchor_strength, default=default, metavar="STRENGTH",
                        help=f"sensor anchoring: each sensor bone (forearms, lower legs, head) turns this share of "
                             f"the way to its measured orientation (gaip_blender.sensor_anchor; default "
                             f"{DEFAULT_STRENGTH:g}; 0: the network's own)")
