"""--mirror on|off, shared by the commands that run the engine offline (evaluate, bake, model_report)."""


def add_mirror_argument(parser, default=None):
    parser.add_argument("--mirror", choices=("on", "off"), default=default,
                        help="offline solves: average the take's solve with its mirror image's, mirrored back "
                             "(gaip_blender.mirror_mean; default: the model card's choice, else on; twice the "
                             "graph's work). Online solves never mirror")


def mirror_of(args):
    """True, False, or None (the engine's default)."""
    value = getattr(args, "mirror", None)
    return None if value is None else value == "on"
