"""Both examples of Deng & Luo, "Distributed Nash equilibrium seeking for noncooperative games
of high-order nonlinear multi-agent systems over weight-unbalanced digraphs", from Python:

- Example 1: ten vehicles (second-order, with drag) forming a star, under the state-based
  law (s.al) and the output-based law (o.al);
- Example 2: six turbine generators in an electricity market (fourth order), under (s.al).

Each figure is saved to the folder given as the first argument (default
``out/python-examples``). Run from the repository's root:

    python docs/examples/paper_examples.py [FOLDER]
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import nashflow as nf

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def formation(result: nf.Result, path: Path) -> None:
    """The vehicles' paths in the plane, from their starts (circles) to the star (crosses)."""
    fig, ax = plt.subplots(figsize=(6, 6))
    for i in range(result.x.shape[1]):
        line = ax.plot(result.x[:, i, 0], result.x[:, i, 1], linewidth=1.0)[0]
        ax.plot(*result.x[0, i], "o", color=line.get_color())
        ax.plot(*result.x_star[i], "x", color=line.get_color(), markersize=9)
    ax.set_aspect("equal")
    ax.set_xlabel("position, axis 1 (m)")
    ax.set_ylabel("position, axis 2 (m)")
    ax.set_title(f"{result.summary['scenario']}: paths to the star")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(out: Path) -> int:
    out.mkdir(parents=True, exist_ok=True)
    for name in ["paper-example1-state", "paper-example1-output"]:
        r = nf.Scenario.load(SCENARIOS / f"{name}.toml").run().raise_for_status()
        formation(r, out / f"{name}-paths.png")
        plt.close(r.plot(out / f"{name}.png"))
        error = float(np.max(np.linalg.norm(r.x[-1] - r.x_star, axis=1)))
        print(f"{name}: largest distance to the star at t = {r.t[-1]:g}: {error:.3e} m")

    ex2 = nf.Scenario.load(SCENARIOS / "paper-example2-state.toml")
    r = ex2.run().raise_for_status()
    plt.close(r.plot(out / "paper-example2-state.png"))
    print(
        f"paper-example2-state: relative distance {r.summary['final']['relative_distance']:.3e} "
        f"at t = {r.t[-1]:g} s, equilibrium powers {np.round(r.x_star[:, 0], 3).tolist()}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/python-examples")))
