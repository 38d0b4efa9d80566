"""The README's Python blocks run as written (from the repository root), so they cannot drift."""

import os
import re

import pytest

from conftest import ROOT


def blocks():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, re.S)


def test_the_readme_has_python_blocks():
    assert blocks()


@pytest.mark.parametrize("code", blocks())
def test_python_block_runs(code, capsys):
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        exec(compile(code, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)
    out = capsys.readouterr().out
    assert "CERTIFIED" in out or not out
