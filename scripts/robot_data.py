"""Where the installed example-robot-data wheel keeps its robots (shared by urdf_corpus.py and corpus_loop.py)."""

import os
import sys
import sysconfig


def robots_dir():
    """The robots folder of the installed example-robot-data (a cmeel wheel)."""
    for base in {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]} | set(sys.path):
        d = os.path.join(base, "cmeel.prefix", "share", "example-robot-data", "robots")
        if os.path.isdir(d):
            return d
    sys.exit("example-robot-data is not installed (python3 -m pip install example-robot-data)")
