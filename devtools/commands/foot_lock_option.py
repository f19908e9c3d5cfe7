"""--foot-lock on|off, shared by the commands that run the engine with a root translation."""


def add_foot_lock_argument(parser):
    parser.add_argument("--foot-lock", choices=("on", "off"), default="on",
                        help="with a root translation, keep each foot the contact head puts on the ground where "
                             "it landed, by IK of hip and knee (gaip_blender.foot_lock; default on; off keys "
                             "the legs as the pose gives them)")


def foot_lock_of(args):
    return getattr(args, "foot_lock", "on") == "on"
