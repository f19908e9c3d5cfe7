"""`python -m gaip_blender <command> ...`: the developer command line (devtools/cli.py).

An entry point, not part of the shipped runtime: the zips leave it out, and it is the one module of
gaip_blender/ that may reach the developer tools above it.
"""
import sys

from gaip_mocap.devtools.cli import main

if __name__ == "__main__":
    sys.exit(main())
