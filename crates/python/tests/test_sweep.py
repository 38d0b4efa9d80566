"""armctl.sweep against `armctl sweep` on the same sweep file: the same results table byte for byte, the folder's
refusals, progress reporting and the dict-of-columns form without pandas."""

import subprocess

import numpy as np
import pytest

import armctl
from conftest import ROOT

GAINS = ROOT / "scenarios" / "sweeps" / "thesis-gains.toml"


def small_sweep(tmp_path):
    """The gain sweep on a 3 x 2 grid over 0.5 s (6 runs), written beside its base scenario."""
    text = GAINS.read_text().replace('scenario = "../thesis.toml"', f'scenario = "{ROOT / "scenarios" / "thesis.toml"}"')
    text = text.replace("count = 10 }", "count = 3 }", 1).replace("count = 10 }", "count = 2 }", 1)
    text += '\n[set]\n"simulation.t_end" = 0.5\n'
    path = tmp_path / "small.toml"
    path.write_text(text)
    return path


def test_sweep_equals_the_command_line(armctl_bin, tmp_path):
    path = small_sweep(tmp_path)
    subprocess.run([armctl_bin, "sweep", str(path), "-q", "--no-figures", "--out", str(tmp_path / "cli")], check=True)
    table = armctl.sweep(path, out=tmp_path / "py", threads=2, figures=False, progress=False)
    ours = (tmp_path / "py" / "results.csv").read_text()
    theirs = (tmp_path / "cli" / "results.csv").read_text()
    assert ours == theirs
    assert len(table) == 6
    assert list(table["status"]) == ["ok"] * 6
    manifest = armctl.sweep_manifest(tmp_path / "py")
    assert manifest["state"] == "complete" and manifest["summary"]["runs"] == 6
    assert table.attrs["sweep"]["fingerprint"] == manifest["fingerprint"]


def test_sweep_progress_and_refusals(tmp_path):
    path = small_sweep(tmp_path)
    seen = []
    results, manifest = armctl._armctl._sweep(str(path), str(tmp_path / "p"), 1, False, None, False, lambda d, t: seen.append((d, t)))
    assert seen[-1] == (6, 6) and manifest["summary"]["runs"] == 6
    with pytest.raises(armctl.OutputError, match="already holds this sweep"):
        armctl.sweep(path, out=tmp_path / "p", progress=False)
    again = armctl.sweep(path, out=tmp_path / "p", resume=True, progress=False)
    assert len(again) == 6
    other = tmp_path / "other.toml"
    other.write_text(path.read_text().replace('name = "thesis-gains"', 'name = "other"'))
    with pytest.raises(armctl.OutputError, match="holds another sweep"):
        armctl.sweep(other, out=tmp_path / "p", progress=False)
    bad = tmp_path / "bad.toml"
    bad.write_text(path.read_text().replace("controller.kp_scale", "controller.nope"))
    with pytest.raises(armctl.ScenarioError, match="nope"):
        armctl.sweep(bad, out=tmp_path / "bad", progress=False)


def test_table_without_pandas(tmp_path, monkeypatch):
    path = small_sweep(tmp_path)
    armctl.sweep(path, out=tmp_path / "t", progress=False, figures=False)
    import builtins

    real = builtins.__import__

    def no_pandas(name, *a, **k):
        if name == "pandas":
            raise ImportError
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    from armctl.sweeps import _table

    cols = _table(tmp_path / "t" / "results.csv")
    assert isinstance(cols["run_id"], np.ndarray) and len(cols["run_id"]) == 6
    assert cols["status"] == ["ok"] * 6
