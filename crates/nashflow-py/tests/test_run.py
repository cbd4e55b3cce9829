"""Runs from Python: failures midway, Ctrl-C, the GIL, sweeps, Python games and figures."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import nashflow as nf
from conftest import SCENARIOS

EX2 = SCENARIOS / "paper-example2-state.toml"
RING = SCENARIOS / "ring-10-state.toml"


def long_run() -> nf.Scenario:
    """A run of several seconds: a ring of 200 players to a far horizon."""
    return nf.Scenario.load(RING).set(
        {"graph.nodes": 200, "game.players": 200, "simulation.t_end": 1.0e6}
    )


def test_a_run_that_fails_midway_returns_its_result() -> None:
    r = nf.Scenario.load(EX2).set("simulation.max_steps", 1000).run()
    assert r.summary["stop_kind"] == "step_limit"
    assert not r.ok
    assert len(r.t) >= 2 and r.t[-1] < 1000.0
    with pytest.raises(nf.RunError, match="max_steps"):
        r.raise_for_status()
    assert nf.Scenario.load(EX2).run().raise_for_status().ok


def test_ctrl_c_raises_keyboard_interrupt_promptly() -> None:
    s = long_run()
    sent: list[float] = []

    def interrupt() -> None:
        sent.append(time.perf_counter())
        os.kill(os.getpid(), signal.SIGINT)

    # Python installs its Ctrl-C handler only when SIGINT is not ignored at start-up, and a
    # background job of a non-interactive shell starts with it ignored: install it here
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.3, interrupt)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            s.run()
        latency = time.perf_counter() - sent[0]
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    # the promise is 0.1 s (one 50 ms poll plus one step); the bound here leaves room for a
    # loaded machine, and only fails when the run did not stop at its next poll
    assert latency < 1.0, latency


def test_the_gil_is_released_while_a_run_integrates() -> None:
    s = nf.Scenario.load(EX2).set("simulation.rtol", 1e-12).set("simulation.atol", 1e-12)
    ticks = 0
    done = threading.Event()

    def count() -> None:
        nonlocal ticks
        while not done.is_set():
            ticks += 1
            time.sleep(0.001)

    counter = threading.Thread(target=count)
    counter.start()
    started = time.perf_counter()
    s.run()
    elapsed = time.perf_counter() - started
    done.set()
    counter.join()
    # with the GIL held for the whole run the counter could not tick at all
    assert elapsed < 0.05 or ticks >= 10, (elapsed, ticks)


def test_sweep_rows_equal_the_runs_one_by_one() -> None:
    s = nf.Scenario.load(EX2).set("simulation.t_end", 200.0)
    rows = nf.sweep(s, grid={"algorithm.eps": [10.0, 20.0], "algorithm.alpha3": [200, 400]}, jobs=2)
    assert [r["point"] for r in rows] == [1, 2, 3, 4]
    assert [(r["algorithm.eps"], r["algorithm.alpha3"]) for r in rows] == [
        (10.0, 200), (10.0, 400), (20.0, 200), (20.0, 400),
    ]
    for row in rows:
        one = s.set("algorithm.eps", row["algorithm.eps"]).set("algorithm.alpha3", row["algorithm.alpha3"]).run()
        assert row["stop_kind"] == one.summary["stop_kind"]
        assert row["steps"] == one.summary["solver"]["steps"]
        assert row["final_relative_distance"] == one.summary["final"]["relative_distance"]
        assert row["convergence_rate"] == one.summary["convergence_rate"]
        assert row["converged"] == one.summary["converged"]
        assert row["wall_seconds"] > 0
    assert list(rows[0]) == ["point", "algorithm.eps", "algorithm.alpha3", *nf.SWEEP_COLUMNS]


def test_sweep_records_refused_points_and_frames() -> None:
    pd = pytest.importorskip("pandas")
    s = nf.Scenario.load(EX2).set("simulation.t_end", 50.0)
    frame = nf.sweep(s, grid={"algorithm.eps": [20.0, -1.0]}, jobs=1, as_frame=True)
    assert isinstance(frame, pd.DataFrame)
    assert list(frame["stop_kind"]) == ["finished", "invalid"]
    assert "algorithm.eps" in frame["message"][1]
    with pytest.raises(nf.ScenarioError):
        nf.sweep(s, grid={"algorithm.eps": [-1.0, 20.0]})
    with pytest.raises(ValueError, match="jobs"):
        nf.sweep(s, grid={"algorithm.eps": [20.0]}, jobs=0)


def market_gradient(i: int, x: np.ndarray) -> np.ndarray:
    """Example 2's ∇_i J_i in Python: b_i + 2 c_i P_i − (p0 − p1 ΣP) + p1 P_i."""
    b = [36.80, 13.73, 17.14, 20.41, 15.28, 14.07]
    c = [0.27, 0.15, 0.23, 0.10, 0.18, 0.32]
    p = x[:, 0]
    return np.array([b[i] + 2 * c[i] * p[i] - (200.0 - 0.1 * p.sum()) + 0.1 * p[i]])


def test_python_game_matches_the_built_in_game() -> None:
    s = nf.Scenario.load(EX2).set("simulation.t_end", 2.0)
    game = nf.Game.from_python(6, 1, gradient=market_gradient)
    py = s.with_game(game)
    assert np.allclose(py.equilibrium(), s.equilibrium(), rtol=0, atol=1e-8)
    a, b = py.run(), s.run()
    assert game.calls > 0
    assert np.allclose(a.x, b.x, rtol=1e-6, atol=1e-6)
    assert a.summary["final"]["relative_distance"] == pytest.approx(
        b.summary["final"]["relative_distance"], rel=1e-3, abs=1e-8
    )
    # the game survives set()
    assert py.set("algorithm.eps", 10.0).run().summary["stop_kind"] == "finished"


def test_python_game_errors_are_raised() -> None:
    s = nf.Scenario.load(EX2).set("simulation.t_end", 10.0)

    def broken(i: int, x: np.ndarray) -> np.ndarray:
        raise ArithmeticError("boom in player %d" % i)

    with pytest.raises(ArithmeticError, match="boom"):
        s.with_game(nf.Game.from_python(6, 1, gradient=broken)).run()
    with pytest.raises(ValueError, match="returned 2 values"):
        s.with_game(nf.Game.from_python(6, 1, gradient=lambda i, x: [0.0, 0.0])).run()
    with pytest.raises(nf.ScenarioError, match="players"):
        s.with_game(nf.Game.from_python(5, 1, gradient=market_gradient))
    with pytest.raises(TypeError, match="callable"):
        nf.Game.from_python(6, 1, gradient=3)  # type: ignore[arg-type]


def test_plot_and_progress(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("matplotlib")
    r = nf.Scenario.load(EX2).set("simulation.t_end", 20.0).run(progress=True)
    r.plot(tmp_path / "ex2.png")
    assert (tmp_path / "ex2.png").stat().st_size > 10_000
    assert "paper-example2-state: t = " in capsys.readouterr().err
