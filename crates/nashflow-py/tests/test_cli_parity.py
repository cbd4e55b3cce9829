"""The bindings report exactly what the tool writes: summary.json, trajectory.csv and
check --json, for the paper's examples."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import nashflow as nf
from conftest import SCENARIOS, run_cli


def without_wall_times(summary: dict[str, Any]) -> dict[str, Any]:
    copy = json.loads(json.dumps(summary))
    del copy["solver"]["wall_seconds"]
    return copy


def test_example2_in_five_lines_matches_summary_json(tmp_path: Path) -> None:
    # the paper's Example 2 from Python: two lines
    import nashflow as nf

    r = nf.Scenario.load(SCENARIOS / "paper-example2-state.toml").run()

    out = tmp_path / "ex2"
    done = run_cli("run", str(SCENARIOS / "paper-example2-state.toml"), "--no-plots", "--out", str(out))
    assert done.returncode == 0, done.stderr
    written = json.loads((out / "summary.json").read_text())
    assert set(r.summary) == set(written)
    # every number bit for bit (JSON floats are shortest round-trip), wall times aside
    assert without_wall_times(r.summary) == without_wall_times(written)
    assert r.summary["final"]["relative_distance"] < 1e-6  # it converges, as in the paper


@pytest.mark.parametrize(
    "name", ["paper-example1-state", "paper-example1-output", "paper-example2-output"]
)
def test_trajectory_equals_trajectory_csv(tmp_path: Path, name: str) -> None:
    s = nf.Scenario.load(SCENARIOS / f"{name}.toml").set("simulation.t_end", 5.0)
    r = s.run()
    out = tmp_path / name
    done = run_cli(
        "run", str(SCENARIOS / f"{name}.toml"), "--set", "simulation.t_end=5.0",
        "--no-plots", "--out", str(out),
    )
    assert done.returncode == 0, done.stderr
    with open(out / "trajectory.csv", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array([[float(v) for v in row] for row in rows[1:]])
    n, m = s.players, s.dim
    assert header[: 1 + n * m] == ["t"] + [f"x_{i}_{k}" for i in range(1, n + 1) for k in range(1, m + 1)]
    assert r.x.shape == (len(body), n, m)
    # the CSV keeps the shortest round-trip digits: equal to the last bit
    assert np.array_equal(r.t, body[:, 0])
    assert np.array_equal(r.x.reshape(len(body), n * m), body[:, 1 : 1 + n * m])
    assert np.array_equal(r.distance, body[:, 1 + n * m])
    assert np.array_equal(r.estimate_error, body[:, 2 + n * m])
    assert list(r.to_pandas().columns) == header + ["relative_distance"]
    written = json.loads((out / "summary.json").read_text())
    assert without_wall_times(r.summary) == without_wall_times(written)
    assert np.array_equal(r.x_star, np.array(written["equilibrium"]))


def test_check_equals_check_json() -> None:
    path = SCENARIOS / "paper-example2-state.toml"
    got = nf.Scenario.load(path).set("algorithm.eps", 10.0).check()
    done = run_cli("check", str(path), "--json", "--set", "algorithm.eps=10.0")
    assert done.returncode == 0, done.stderr
    assert got == json.loads(done.stdout)


def test_check_with_sampling_and_limits_equals_check_json() -> None:
    path = SCENARIOS / "paper-example2-state.toml"
    s = nf.Scenario.load(path).set("controller", {"period": 0.001, "method": "exact"})
    got = s.check(limits=True)
    done = run_cli(
        "check", str(path), "--json", "--limits", "--set", 'controller={period = 0.001, method = "exact"}'
    )
    assert done.returncode == 0, done.stderr
    assert got == json.loads(done.stdout)
    assert got["sampled"]["verdict"] == "stable"
    assert got["sampled"]["max_control_period"] > 0.001


def test_check_run_equals_check_run_json() -> None:
    path = SCENARIOS / "paper-example2-state.toml"
    report = nf.Scenario.load(path).check(run=True)
    done = run_cli("check", str(path), "--json", "--run")
    assert done.returncode == 0, done.stderr
    assert report == json.loads(done.stdout)
    assert report["measured_rate"] == pytest.approx(report["predicted_rate"], rel=0.1)


def test_compare_laws_equals_laws_json(tmp_path: Path) -> None:
    path = SCENARIOS / "paper-example2-state.toml"
    laws = ["state", "consensus-gradient", "consensus-gradient:cascade"]
    s = nf.Scenario.load(path).set("simulation.t_end", 50.0)
    rows = nf.compare(s, laws)
    out = tmp_path / "laws"
    done = run_cli(
        "compare", str(path), "--laws", ",".join(laws), "--set", "simulation.t_end=50.0",
        "--out", str(out),
    )
    assert done.returncode == 0, done.stderr
    assert rows == json.loads((out / "laws.json").read_text())
    # the paper's law has not settled in 50 s; applied directly the baseline diverges on
    # these 4th-order players; as a cascade it converges
    assert [r["outcome"] for r in rows] == ["not settled", "diverged", "converged"]
    assert rows[1]["spectral_abscissa"] > 0 > rows[2]["spectral_abscissa"]
    assert rows[0]["law"] == "state" and rows[2]["law"] == "consensus-gradient:cascade"
    frame = nf.compare(s, ["consensus-gradient:cascade"], as_frame=True)
    assert list(frame["outcome"]) == ["converged"]
    with pytest.raises(nf.ScenarioError, match="algorithm.mu"):
        nf.compare(s, ["output"])
    # one law twice, under any spelling, and a string that is not a list of laws
    with pytest.raises(ValueError, match="are one law \\(state\\): give each law once"):
        nf.compare(s, ["state", " state"])
    with pytest.raises(TypeError, match="not one string"):
        nf.compare(s, "state")  # type: ignore[arg-type]


def test_gradient_play_is_marked_not_distributed_and_refuses_a_network() -> None:
    s = nf.Scenario.load(SCENARIOS / "paper-example2-state.toml").set("simulation.t_end", 5.0)
    rows = nf.compare(s, ["gradient-play:cascade", "consensus-gradient:cascade"])
    assert [r["distributed"] for r in rows] == [False, True]
    # the same closed loop but for the estimates: the same slowest mode (the tracking poles)
    assert rows[0]["outcome"] == "converged"
    assert rows[0]["spectral_abscissa"] == pytest.approx(-20.0, rel=1e-3)
    with pytest.raises(nf.ScenarioError, match="sends no messages") as refused:
        nf.compare(s.set("network.period", 0.05), ["gradient-play"])
    assert refused.value.key == "network"
