"""Shared fixtures of the armctl Python tests: the repository's folders and the `armctl` binary to compare with."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]
URDF = ROOT / "assets" / "urdf"


@pytest.fixture(scope="session")
def armctl_bin():
    """The command-line binary (ARMCTL_BIN, else target/release/armctl built by cargo)."""
    exe = os.environ.get("ARMCTL_BIN")
    if exe:
        return exe
    exe = ROOT / "target" / "release" / "armctl"
    if not exe.exists():
        subprocess.run(["cargo", "build", "--release", "-q", "-p", "armctl-cli"], cwd=ROOT, check=True)
    return str(exe)
