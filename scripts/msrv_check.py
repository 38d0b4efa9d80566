#!/usr/bin/env python3
"""MSRV check without a second toolchain: no crate of the build (ours or a dependency in Cargo.lock) declares a
`rust-version` above the workspace's. Clippy's `incompatible_msrv` lint (on by default, denied in CI) checks the other
half: no standard-library item newer than `rust-version` is used. Exit 1 naming the crates that need more."""
import json
import subprocess
import sys


def version(text):
    parts = [int(x) for x in text.split(".")]
    return tuple(parts + [0] * (3 - len(parts)))


meta = json.loads(subprocess.check_output(["cargo", "metadata", "--format-version", "1", "--locked", "-q"]))
ours = {p["id"]: p for p in meta["packages"] if p["id"] in meta["workspace_members"]}
msrv = {p["rust_version"] for p in ours.values()}
if len(msrv) != 1 or None in msrv:
    sys.exit(f"the workspace's crates declare {sorted(map(str, msrv))}: one rust-version expected")
msrv = msrv.pop()
above = sorted(
    f"{p['name']} {p['version']} needs {p['rust_version']}"
    for p in meta["packages"]
    if p.get("rust_version") and version(p["rust_version"]) > version(msrv)
)
if above:
    print(f"rust-version {msrv} is too low for:", *above, sep="\n  ")
    sys.exit(1)
declared = sum(1 for p in meta["packages"] if p.get("rust_version"))
print(f"rust-version {msrv}: none of the {len(meta['packages'])} crates ({declared} declare one) needs more")
