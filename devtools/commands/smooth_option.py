"""--smooth SIGMA, shared by the commands that run the engine (evaluate, bake)."""
import argparse

from gaip_mocap.gaip_blender.output_smoothing import DEFAULT_SIGMA, check_sigma


def smoothing_sigma(text):
    """argparse type of --smooth: a number of frames >= 0."""
    try:
        return check_sigma(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a smoothing sigma in frames >= 0 (0: off), got {text!r}") from None


def add_smooth_argument(parser):
    parser.add_argument("--smooth", type=smoothing_sigma, default=None, metavar="SIGMA",
                        help=f"output smoothing: a Gaussian over time of SIGMA frames on the pose (default "
                             f"{DEFAULT_SIGMA:g}; 0: the network's raw output)")
