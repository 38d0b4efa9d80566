#!/usr/bin/env python3
"""More real URDF files than example-robot-data: the robot files bundled in three PyPI wheels, printed one path per line.

    python3 scripts/urdf_corpus.py --armctl target/release/armctl $(python3 scripts/urdf_sets.py)
    python3 scripts/corpus_loop.py --armctl target/release/armctl $(python3 scripts/urdf_sets.py)

The wheels (`pybullet` 3.2.7's `pybullet_data`, `rtb-data` 2.0.0 of the Robotics Toolbox for Python, `icub-models`
3.2.0) are fetched with `pip download --no-deps` into the cache folder (default `target/urdf-sets`) and only their
`*.urdf` files are unpacked. pybullet_data's `random_urdfs/` (1000 generated single-body objects) are left out but
for the first `--random` of them.
"""

import argparse
import glob
import os
import subprocess
import sys
import zipfile

WHEELS = ["pybullet==3.2.7", "rtb-data==2.0.0", "icub-models==3.2.0"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cache", default=os.path.join(os.path.dirname(__file__), "..", "target", "urdf-sets"))
    ap.add_argument("--random", type=int, default=15, help="how many of pybullet_data's random_urdfs to keep")
    args = ap.parse_args()
    cache = os.path.abspath(args.cache)
    os.makedirs(cache, exist_ok=True)
    for spec in WHEELS:
        name = spec.split("==")[0].replace("-", "_")
        version = spec.split("==")[1]
        if not glob.glob(os.path.join(cache, f"{name}-{version}-*.whl")):
            subprocess.run([sys.executable, "-m", "pip", "download", "-q", "--no-deps", spec, "-d", cache],
                           check=True, stdout=sys.stderr)
    files = []
    for whl in sorted(glob.glob(os.path.join(cache, "*.whl"))):
        root = os.path.join(cache, os.path.basename(whl).split("-")[0])
        with zipfile.ZipFile(whl) as z:
            for member in z.namelist():
                if not member.endswith(".urdf"):
                    continue
                parts = member.split("/")
                if "random_urdfs" in parts:
                    k = parts.index("random_urdfs")
                    if len(parts) <= k + 1 or not parts[k + 1].isdigit() or int(parts[k + 1]) >= args.random:
                        continue
                path = os.path.join(root, member)
                if not os.path.exists(path):
                    z.extract(member, root)
                files.append(path)
    print("\n".join(sorted(files)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
