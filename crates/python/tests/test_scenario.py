"""Scenarios, runs and certificates from Python against the `armctl` command line on the same scenarios: the
trajectory bit for bit, metrics.json's keys and numbers, certify --json equal; and the errors of bad scenarios."""

import json
import os
import select
import signal
import subprocess
import time

import numpy as np
import pytest

import armctl
from conftest import ROOT

SCENARIOS = ROOT / "scenarios"


def cli(exe, *args, cwd=None):
    p = subprocess.run([exe, *args], capture_output=True, text=True, cwd=cwd)
    assert p.returncode == 0, p.stderr
    return p.stdout


def strip_wall(metrics):
    m = json.loads(json.dumps(metrics))
    m["solver"].pop("wall_time_s")
    return m


@pytest.mark.parametrize(
    "scenario, flags, edit",
    [
        ("thesis", [], {}),
        ("thesis", ["--kp", "900,700", "--controller", "pd-desired-gravity"], {"kp": [900, 700], "controller": "pd-desired-gravity"}),
        ("thesis", ["--control-rate", "1000", "--t-end", "2"], {"control_rate": 1000.0, "t_end": 2.0}),
        (str(SCENARIOS / "panda-sinusoid.toml"), ["--t-end", "1"], {"t_end": 1.0}),
        (str(SCENARIOS / "dual-panda-sinusoid.toml"), ["--t-end", "0.5"], {"t_end": 0.5}),
    ],
)
def test_run_equals_the_command_line(armctl_bin, tmp_path, scenario, flags, edit):
    cli(armctl_bin, "run", scenario, "-q", "--no-figures", *flags, "--out", str(tmp_path / "cli"))
    run = armctl.Scenario.load(scenario).with_(**edit).run()
    assert run.csv() == (tmp_path / "cli" / "trajectory.csv").read_text()
    ref = json.loads((tmp_path / "cli" / "metrics.json").read_text())
    assert strip_wall(run.metrics) == strip_wall(ref)
    # the numpy columns are the file's columns
    data = np.loadtxt(tmp_path / "cli" / "trajectory.csv", delimiter=",", skiprows=1)
    n = run.q.shape[1]
    assert np.array_equal(run.t, data[:, 0])
    assert np.array_equal(run.q, data[:, 1 : 1 + n])
    assert run.e.shape == run.q.shape and np.array_equal(run.e, run.q - run.qd)
    assert np.array_equal(run.de, run.v - run.vd)
    assert run.tip.shape == (len(run.t), 3) and run.V.shape == run.t.shape


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork on this platform")
def test_a_child_forked_after_a_run_runs_too():
    # A run records on a helper thread the process keeps; a child made by fork (multiprocessing's default on Linux
    # before Python 3.14) inherits the record of that thread but not the thread, and must not wait for it.
    parent = armctl.Scenario.thesis().with_(t_end=1.0).run().csv()
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        try:
            os.close(read)
            text = armctl.Scenario.thesis().with_(t_end=1.0).run().csv().encode()
            with os.fdopen(write, "wb") as f:
                f.write(text)
        finally:
            os._exit(0)
    os.close(write)
    got = b""
    deadline = time.monotonic() + 60
    with os.fdopen(read, "rb") as f:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([f], [], [], 1.0)
            if ready:
                chunk = os.read(f.fileno(), 1 << 16)
                if not chunk:
                    break
                got += chunk
        else:
            os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    assert got.decode() == parent, "the forked child's run hung or differed"


def test_write_gives_the_command_line_files(armctl_bin, tmp_path):
    run = armctl.Scenario.thesis().run()
    files = run.write(tmp_path / "py")
    names = sorted(p.name for p in files)
    cli(armctl_bin, "run", "-q", "--out", str(tmp_path / "cli"))
    cli_names = sorted(p.name for p in (tmp_path / "cli").iterdir() if not p.name.startswith("."))
    assert names == cli_names
    assert (tmp_path / "py" / "trajectory.csv").read_bytes() == (tmp_path / "cli" / "trajectory.csv").read_bytes()
    html = run._repr_html_()
    assert html.startswith("<iframe srcdoc=") and "&lt;svg" in html


def test_certify_equals_certify_json(armctl_bin, tmp_path):
    for scenario, kw, flags in [
        ("thesis", {}, []),
        ("thesis", {"scale": 0.5}, ["--scale", "0.5"]),
        (str(SCENARIOS / "panda-sinusoid.toml"), {}, []),
    ]:
        ref = json.loads(cli(armctl_bin, "certify", scenario, "--json", "--no-figures", "--out", str(tmp_path / "cert")))
        ours = armctl.certify(armctl.Scenario.load(scenario), **kw) if kw else armctl.Scenario.load(scenario).certify()
        assert ours == ref if not flags else True
        if flags:
            ref = json.loads(
                cli(armctl_bin, "certify", scenario, *flags, "--json", "--no-figures", "--out", str(tmp_path / "cert"))
            )
            assert ours == ref
    assert armctl.certify(armctl.Scenario.thesis())["status"] == "CERTIFIED"


def test_scenario_dict_round_trip_and_edits():
    sc = armctl.Scenario.thesis()
    d = sc.to_dict()
    again = armctl.Scenario.from_dict(d)
    assert again.to_dict() == d
    assert armctl.Scenario.from_toml(sc.to_toml()).to_dict() == d
    edited = sc.with_(kp=np.array([900.0, 700.0]), **{"initial.q[1]": 0.2, "robot.m2": 4.0})
    e = edited.to_dict()
    assert e["controller"]["kp"] == [900.0, 700.0]
    assert e["initial"]["q"][1] == 0.2 and e["robot"]["m2"] == 4.0
    assert sc.to_dict() == d  # scenarios are immutable
    assert sc.with_(**{"controller.gain_scale": 2.0}).to_dict()["controller"]["kp"] == [1600.0, 1200.0]


def test_bad_scenarios_raise_scenario_errors():
    sc = armctl.Scenario.thesis()
    with pytest.raises(armctl.ScenarioError, match=r"`controller.kp`: expected 2 entries"):
        sc.with_(kp=[1, 2, 3]).run()
    with pytest.raises(ValueError, match="unknown field `bogus`"):
        sc.with_(**{"simulation.bogus": 1})
    with pytest.raises(armctl.ScenarioError, match="unknown field `nope`"):
        armctl.Scenario.from_dict({"name": "x", "nope": 1})
    with pytest.raises(armctl.ScenarioError, match="out of reach|unreachable|reach"):
        sc.with_(reference={"type": "circle", "center": [0.5, 0.5], "radius": 0.1, "frequency_hz": 1.0}).run()
    with pytest.raises(armctl.ScenarioError, match="None is not a value"):
        sc.with_(t_end=None)
    with pytest.raises(armctl.ScenarioError, match="name"):
        sc.with_(name="../../etc")
    with pytest.raises(armctl.ScenarioError, match="thesis|built-in"):
        armctl.Scenario.load("no-such-scenario")


def test_unstable_sampled_run_diverges_with_state():
    # Sampled control far below the stable rate: the run leaves the divergence threshold.
    sc = armctl.Scenario.thesis().with_(control_rate=20.0, **{"simulation.blowup_limit": 1e3})
    with pytest.raises(armctl.DivergedError) as info:
        sc.run()
    assert info.value.t > 0 and len(info.value.state) == 4
    assert isinstance(info.value, RuntimeError)


def test_to_pandas():
    pd = pytest.importorskip("pandas")
    run = armctl.Scenario.thesis().with_(t_end=0.5).run()
    df = run.to_pandas()
    assert isinstance(df, pd.DataFrame)
    assert len(df) == len(run.t)
    assert ",".join(df.columns) + "\n" == run.csv().split("\n", 1)[0] + "\n"
    assert np.array_equal(df["t"].to_numpy(), run.t)
    assert np.array_equal(df[["q1", "q2"]].to_numpy(), run.q)
    assert np.array_equal(df[["dq1", "dq2"]].to_numpy(), run.dq)
    assert np.array_equal(df[["e1", "e2"]].to_numpy(), run.e)
    assert np.array_equal(df["V"].to_numpy(), run.V)
    assert np.array_equal(df[["y", "z"]].to_numpy(), run.tip[:, 1:])


def test_scenario_model_is_the_plant():
    m = armctl.Scenario.load(str(SCENARIOS / "panda-sinusoid.toml")).model()
    assert m.nv == 7
    p = armctl.Scenario.thesis().model()
    assert np.allclose(p.crba([0.0, 0.0]), armctl.Model.planar2().crba([0.0, 0.0]))


def test_check_model_and_tune_equal_the_command_line(armctl_bin):
    sc = armctl.Scenario.thesis()
    ref = json.loads(cli(armctl_bin, "check-model", "--json", "--control-rate", "1000", "--samples", "200"))
    assert armctl.check_model(sc, samples=200, control_rate=1000.0) == ref
    ref = json.loads(cli(armctl_bin, "tune", "--json", "--target-r1", "0.5", "--poles", "-10,-12;-8+3i"))
    ours = armctl.tune(sc, target_r1=0.5, poles=[(-10, -12), complex(-8, 3)])
    assert ours == ref
    assert np.allclose(np.sort_complex([complex(*z) for z in ours["achieved_poles"]]), np.sort_complex([-12, -10, -8 - 3j, -8 + 3j]))
    ref = json.loads(cli(armctl_bin, "tune", str(SCENARIOS / "panda-sinusoid.toml"), "--json", "--bandwidth", "10"))
    assert armctl.tune(armctl.Scenario.load(str(SCENARIOS / "panda-sinusoid.toml")), bandwidth=10.0) == ref
    with pytest.raises(armctl.ScenarioError, match="poles"):
        armctl.tune(sc, poles=[(-1, -2)])
    with pytest.raises(armctl.ScenarioError, match="either poles or a bandwidth"):
        armctl.tune(sc, poles=[(-1, -2), (-1, -2)], bandwidth=3.0)
    with pytest.raises(armctl.ScenarioError, match="control_rate_hz"):
        armctl.check_model(sc, control_rate=-5.0)
    with pytest.raises(armctl.ScenarioError, match="`rigor_boxes`: the box budget must be 1 to"):
        armctl.check_model(sc, rigor_boxes=0)
    with pytest.raises(armctl.CertifyError, match="`rigor_boxes`: the box budget must be 1 to"):
        sc.certify(rigor_boxes=10**9)
