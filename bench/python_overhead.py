"""The cost of calling nashflow from Python, measured side by side in the same calls: the
wall time of ``Scenario.run()`` against the wall time of its Rust part (the equilibrium, the
simulation and the summary, what ``nashflow run`` computes before writing files), timed in
Rust inside the same run. The difference is what the binding adds: the worker thread, the
numpy arrays, the summary parsed into a dict, the ``Result``.

    python bench/python_overhead.py [REPEATS]
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

import nashflow as nf

ROOT = Path(__file__).resolve().parents[1]


def market_gradient(b: np.ndarray, c: np.ndarray, p0: float, p1: float):  # type: ignore[no-untyped-def]
    def gradient(i: int, x: np.ndarray) -> np.ndarray:
        p = x[:, 0]
        return np.array([b[i] + 2 * c[i] * p[i] - (p0 - p1 * p.sum()) + p1 * p[i]])

    return gradient


def measure(label: str, s: nf.Scenario, repeats: int) -> None:
    totals, inner = [], []
    for _ in range(repeats):
        started = time.perf_counter()
        raw = s._native.run(False)
        nf.Result(raw)
        totals.append(time.perf_counter() - started)
        inner.append(raw["rust_seconds"])
    total, rust = statistics.median(totals), statistics.median(inner)
    print(
        f"{label:<34} run() {total * 1e3:9.3f} ms   Rust part {rust * 1e3:9.3f} ms   "
        f"beyond {1e3 * (total - rust):7.3f} ms ({100 * (total - rust) / rust:+.2f} %)"
    )


def main(repeats: int) -> None:
    ex2 = nf.Scenario.load(ROOT / "scenarios/paper-example2-state.toml")
    measure("Example 2 (s.al), t = 1000", ex2, repeats)
    ring = nf.Scenario.load(ROOT / "scenarios/ring-10-state.toml").set(
        {"graph.nodes": 50, "game.players": 50}
    )
    measure("ring N = 50, t = 20", ring, max(3, repeats // 10))
    # a Python pseudo-gradient against the same game compiled
    short = ex2.set("simulation.t_end", 20.0)
    b = np.array([36.80, 13.73, 17.14, 20.41, 15.28, 14.07])
    c = np.array([0.27, 0.15, 0.23, 0.10, 0.18, 0.32])
    game = nf.Game.from_python(6, 1, gradient=market_gradient(b, c, 200.0, 0.1))
    measure("Example 2, t = 20, formula game", short, repeats)
    measure("Example 2, t = 20, Python game", short.with_game(game), max(3, repeats // 10))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 50)
