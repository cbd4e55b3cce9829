"""nashflow: distributed Nash-equilibrium seeking for noncooperative games of high-order
nonlinear multi-agent systems over weight-unbalanced digraphs, after Deng & Luo,
*Distributed Nash equilibrium seeking for noncooperative games of high-order nonlinear
multi-agent systems over weight-unbalanced digraphs*.

A thin layer over the Rust library: a :class:`Scenario` is the same validated scenario the
``nashflow`` command-line tool runs (the same TOML file, the same ``--set`` keys, the same
errors), :meth:`Scenario.run` returns the trajectory as numpy arrays with ``summary`` equal
to the tool's ``summary.json``, and :meth:`Scenario.check` returns ``check --json``.

>>> import nashflow as nf
>>> s = nf.Scenario.load("scenarios/paper-example2-state.toml")   # doctest: +SKIP
>>> r = s.set("simulation.t_end", 100.0).run()                    # doctest: +SKIP
>>> r.relative_distance[-1]                                       # doctest: +SKIP

Indices are 0-based in Python (players, array axes), 1-based in scenario files and messages.
See ``docs/python.md`` in the repository.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from typing import (
    TYPE_CHECKING,
    Any,
    Callable,
    Dict,
    List,
    Literal,
    Mapping,
    Optional,
    Sequence,
    Union,
    overload,
)

import numpy as np
import numpy.typing as npt

from ._nashflow import RunError, ScenarioError, __version__
from ._nashflow import _SWEEP_COLUMNS, _PythonGame, _distinct_laws, _run_many, _Scenario

if TYPE_CHECKING:  # pragma: no cover
    import pandas

__all__ = [
    "Game",
    "Result",
    "RunError",
    "Scenario",
    "ScenarioError",
    "__version__",
    "sweep",
    "compare",
]

#: A float array.
Array = npt.NDArray[np.float64]

#: A path to a scenario file.
PathLike = Union[str, "os.PathLike[str]"]


#: "No value given" for :meth:`Scenario.set`.
_UNSET: Any = object()


class Game:
    """A game whose pseudo-gradient is a Python callable, for models that exist only in
    Python (the slow path: every evaluation calls Python; a formula game in the scenario
    file runs in compiled code).

    Build one with :meth:`Game.from_python` and put it in a scenario with
    :meth:`Scenario.with_game`.
    """

    __slots__ = ("_native",)

    def __init__(self, native: _PythonGame) -> None:
        self._native = native

    @classmethod
    def from_python(
        cls,
        players: int,
        dim: int,
        gradient: Callable[[int, Array], Any],
        cost: Optional[Callable[[int, Array], float]] = None,
    ) -> "Game":
        """A game of ``players`` players with decisions in R^``dim``.

        ``gradient(i, x)`` returns ∇_{x_i} J_i (``dim`` floats) for player ``i`` (0-based)
        at the profile ``x`` (an array of shape ``(players, dim)``: player i's own decision
        and its estimates of the others). ``cost(i, x)`` returns J_i, used only by reports.
        The Jacobian the stiff solvers and the equilibrium solver need is taken by central
        differences of ``gradient``. An exception in a callable stops the computation and
        is raised from it.
        """
        return cls(_PythonGame(players, dim, gradient, cost))

    @property
    def calls(self) -> int:
        """How many times ``gradient`` has been called."""
        return int(self._native.calls)


class Scenario:
    """A validated scenario: the TOML scenario file of the ``nashflow`` tool, with every
    default filled in, every draw made and strong connectivity checked. Immutable:
    :meth:`set` and :meth:`with_game` return new scenarios.

    Raises :class:`ScenarioError` (a ``ValueError``) for anything the tool refuses with
    exit code 2, with the same message, its ``key`` and its ``line``.
    """

    __slots__ = ("_native",)

    def __init__(self, native: _Scenario) -> None:
        self._native = native

    @classmethod
    def load(cls, path: PathLike) -> "Scenario":
        """Reads and validates the scenario file at ``path``."""
        return cls(_Scenario.load(os.fspath(path)))

    @classmethod
    def from_toml(cls, text: str) -> "Scenario":
        """Validates scenario text (the contents of a scenario file)."""
        return cls(_Scenario.from_toml(text))

    @classmethod
    def from_dict(cls, sections: Mapping[str, Any]) -> "Scenario":
        """Validates a scenario given as nested dicts with the file's structure, e.g.
        ``{"scenario": {"name": "two"}, "graph": {"nodes": 2, "edges": ["1->2", "2->1"]}, …}``.
        ``None`` values are left out (as keys a file does not write)."""
        return cls(_Scenario.from_dict(dict(sections)))

    def to_toml(self) -> str:
        """The resolved scenario (``scenario.resolved.toml``): rerunning it gives the same
        run."""
        return str(self._native.to_toml())

    @overload
    def set(self, key: str, value: Any) -> "Scenario": ...

    @overload
    def set(self, key: Mapping[str, Any]) -> "Scenario": ...

    def set(self, key: Union[str, Mapping[str, Any]], value: Any = _UNSET) -> "Scenario":
        """A new scenario with ``key`` (a dotted key, as for ``nashflow run --set``) set to
        ``value`` (bool, int, float, str, or lists and dicts of them); or, given a mapping
        of keys to values, with all of them set at once (for changes that only fit
        together, such as ``graph.nodes`` with ``game.players``)."""
        if isinstance(key, str):
            if value is _UNSET:
                raise TypeError("Scenario.set(key, value): the value is missing")
            changes = [(key, value)]
        else:
            if value is not _UNSET:
                raise TypeError("Scenario.set(mapping) takes no value")
            changes = list(key.items())
        return Scenario(self._native.set(changes))

    def with_game(self, game: Game) -> "Scenario":
        """A new scenario with ``game`` in place of the file's ``[game]`` (which must have
        the same number of players and decision dimension). :meth:`to_toml` still shows the
        file's game."""
        return Scenario(self._native.with_game(game._native))

    @property
    def name(self) -> str:
        """``[scenario] name``."""
        return str(self._native.name)

    @property
    def players(self) -> int:
        """N, the number of players."""
        return int(self._native.players)

    @property
    def dim(self) -> int:
        """m, the dimension of each decision."""
        return int(self._native.dim)

    @property
    def order(self) -> int:
        """n, the order of the players' dynamics."""
        return int(self._native.order)

    @property
    def algorithm(self) -> str:
        """``"state"`` for the state-based law (s.al), ``"output"`` for the output-based law
        (o.al)."""
        return str(self._native.algorithm)

    @property
    def t_end(self) -> float:
        """``simulation.t_end``."""
        return float(self._native.t_end)

    def equilibrium(self) -> Array:
        """The reference Nash equilibrium x*, shape ``(players, dim)``, solved centrally by
        damped Newton (the controllers never see it)."""
        return np.asarray(self._native.equilibrium()).reshape(self.players, self.dim)

    def run(self, progress: bool = False) -> "Result":
        """Simulates the scenario from its initial state to ``t_end``.

        The GIL is released while the run integrates; Ctrl-C raises ``KeyboardInterrupt``
        (and returns nothing). A run that stops early (diverged, step size too small, …)
        returns its :class:`Result` with ``summary["stop_kind"]`` set; call
        :meth:`Result.raise_for_status` to turn that into a :class:`RunError`. With
        ``progress``, a line on ``sys.stderr`` shows the simulated time.
        """
        return Result(self._native.run(progress))

    def check(self, run: bool = False, region: float = 10.0, limits: bool = False) -> Dict[str, Any]:
        """The assumption and gain report, exactly ``nashflow check --json`` (``run``:
        ``--run``, ``region``: ``--region``, ``limits``: ``--limits``)."""
        result: Dict[str, Any] = json.loads(self._native.check(run, region, limits))
        return result

    def __repr__(self) -> str:
        return str(self._native.__repr__())


class Result:
    """One run: the samples as numpy arrays and ``summary``, a dict with exactly the keys
    (and values) of the tool's ``summary.json``."""

    __slots__ = (
        "t",
        "x",
        "distance",
        "relative_distance",
        "estimate_error",
        "x_star",
        "estimates",
        "summary",
    )

    t: Array
    """Sample times, shape ``(T,)``."""
    x: Array
    """Decisions, shape ``(T, N, m)``."""
    distance: Array
    """‖x − x*‖ at each sample, shape ``(T,)``."""
    relative_distance: Array
    """‖x − x*‖ / ‖x(0) − x*‖, shape ``(T,)``."""
    estimate_error: Array
    """‖x̂ − 1⊗x‖, how far the estimates are from the true profile, shape ``(T,)``."""
    x_star: Array
    """The reference Nash equilibrium, shape ``(N, m)``."""
    estimates: Optional[Array]
    """x̂ of holder i about player j, shape ``(T, N, N, m)``, when ``[output]
    estimates = true``; else ``None``."""
    summary: Dict[str, Any]
    """``summary.json``."""

    def __init__(self, arrays: Mapping[str, Any]) -> None:
        self.t = arrays["t"]
        self.x = arrays["x"]
        self.distance = arrays["distance"]
        self.relative_distance = arrays["relative_distance"]
        self.estimate_error = arrays["estimate_error"]
        self.x_star = arrays["x_star"]
        self.estimates = arrays.get("estimates")
        self.summary = json.loads(arrays["summary"])

    @property
    def ok(self) -> bool:
        """Whether the run reached t_end (``summary["stop_kind"] == "finished"``)."""
        return bool(self.summary["stop_kind"] == "finished")

    def raise_for_status(self) -> "Result":
        """Raises :class:`RunError` when the run stopped before t_end; returns the result
        otherwise."""
        if not self.ok:
            hint = self.summary.get("hint")
            raise RunError(
                f"the run stopped early: {self.summary['stop_reason']}"
                + (f"\nhint: {hint}" if hint else "")
            )
        return self

    def to_pandas(self) -> "pandas.DataFrame":
        """The trajectory as a DataFrame with the columns of ``trajectory.csv``: ``t``,
        ``x_<i>_<k>`` (1-based), ``distance``, ``estimate_error``, and
        ``relative_distance``. Needs pandas."""
        try:
            import pandas
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError(
                "Result.to_pandas needs pandas: pip install pandas"
            ) from e
        n, m = self.x.shape[1], self.x.shape[2]
        columns: Dict[str, Array] = {"t": self.t}
        for i in range(n):
            for k in range(m):
                columns[f"x_{i + 1}_{k + 1}"] = self.x[:, i, k]
        columns["distance"] = self.distance
        columns["estimate_error"] = self.estimate_error
        columns["relative_distance"] = self.relative_distance
        return pandas.DataFrame(columns)

    def plot(self, path: Optional[PathLike] = None) -> Any:
        """Draws the decisions against x* and the distance to x* (log scale) with matplotlib;
        saves the figure to ``path`` when given. Returns the figure. Needs matplotlib."""
        try:
            import matplotlib

            if path is not None:
                matplotlib.use("Agg", force=False)
            import matplotlib.pyplot as plt
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("Result.plot needs matplotlib: pip install matplotlib") from e
        fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
        n, m = self.x.shape[1], self.x.shape[2]
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for i in range(n):
            for k in range(m):
                c = colours[i % len(colours)]
                label = f"x_{i + 1}" if m == 1 else f"x_{i + 1},{k + 1}"
                top.plot(self.t, self.x[:, i, k], color=c, label=label)
                top.axhline(self.x_star[i, k], color=c, linestyle=":", linewidth=0.8)
        top.set_ylabel("decision")
        top.set_title(f"{self.summary['scenario']} ({self.summary['algorithm']}-based law)")
        if n * m <= 12:
            top.legend(loc="best", fontsize="small", ncol=2)
        positive = np.where(self.distance > 0, self.distance, np.nan)
        bottom.semilogy(self.t, positive, label="‖x − x*‖")
        bottom.semilogy(self.t, np.where(self.estimate_error > 0, self.estimate_error, np.nan),
                        label="estimate error", linestyle="--")
        bottom.set_xlabel("time")
        bottom.set_ylabel("distance")
        bottom.legend(loc="best", fontsize="small")
        fig.tight_layout()
        if path is not None:
            fig.savefig(os.fspath(path), dpi=120)
        return fig

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"Result({s['scenario']!r}: {len(self.t)} samples to t = {s['final']['t']:g}, "
            f"{s['stop_kind']}, relative distance {s['final']['relative_distance']:.3e})"
        )


#: The columns of a sweep row after the point number and the grid keys (those of
#: ``nashflow sweep``'s ``sweep.csv``).
SWEEP_COLUMNS = tuple(_SWEEP_COLUMNS)


def _refused(row: Dict[str, Any], message: str, wall: float) -> None:
    """Fills the outcome of a point that did not run."""
    row.update(dict.fromkeys(SWEEP_COLUMNS))
    row.update(stop_kind="invalid", converged=False, wall_seconds=wall, message=message)


@overload
def sweep(
    scenario: Scenario,
    grid: Mapping[str, Sequence[Any]],
    jobs: Optional[int] = None,
    as_frame: Literal[False] = False,
) -> List[Dict[str, Any]]: ...


@overload
def sweep(
    scenario: Scenario,
    grid: Mapping[str, Sequence[Any]],
    jobs: Optional[int] = None,
    *,
    as_frame: Literal[True],
) -> "pandas.DataFrame": ...


def sweep(
    scenario: Scenario,
    grid: Mapping[str, Sequence[Any]],
    jobs: Optional[int] = None,
    as_frame: bool = False,
) -> Any:
    """Runs ``scenario`` at every combination of the ``grid`` values (keys as for
    :meth:`Scenario.set`; the last key varies fastest), on ``jobs`` threads (default: every
    core, at most ``MAX_JOBS``), and returns one dict per point with the columns of
    ``nashflow sweep``'s
    ``sweep.csv``: ``point`` (1-based), each grid key with its value, then
    ``stop_kind``, ``converged``, ``settling_time``, ``convergence_rate``,
    ``final_relative_distance``, ``steps``, ``wall_seconds`` and ``message``. A point
    whose scenario is refused has ``stop_kind = "invalid"`` and the error as ``message``;
    a refused first point raises :class:`ScenarioError`. With ``as_frame``, a pandas
    DataFrame.
    """
    keys = list(grid)
    axes = [list(grid[k]) for k in keys]
    if not keys or any(len(a) == 0 for a in axes):
        raise ValueError("sweep: the grid needs at least one key, each with at least one value")
    points = math.prod(len(a) for a in axes)
    if points > MAX_POINTS:
        raise ValueError(f"sweep: {points} points, above the limit of {MAX_POINTS}")
    combos = list(itertools.product(*axes))
    rows: List[Dict[str, Any]] = []
    runnable: List[_Scenario] = []
    slots: List[int] = []
    for index, values in enumerate(combos):
        row: Dict[str, Any] = {"point": index + 1}
        row.update(zip(keys, values))
        try:
            s = scenario.set(dict(zip(keys, values)))
        except ScenarioError as e:
            if index == 0:
                raise
            _refused(row, str(e), 0.0)
        else:
            runnable.append(s._native)
            slots.append(index)
        rows.append(row)
    if jobs is None:
        jobs = min(os.cpu_count() or 1, MAX_JOBS)
    for index, (summary, error, wall) in zip(slots, _run_many(runnable, jobs)):
        row = rows[index]
        if summary is None:
            _refused(row, error or "", wall)
            continue
        s = json.loads(summary)
        rel = s["final"]["relative_distance"]
        row.update(
            stop_kind=s["stop_kind"],
            converged=s["converged"],
            settling_time=s["settling_time"],
            convergence_rate=s["convergence_rate"],
            final_relative_distance=rel if rel is not None and np.isfinite(rel) else None,
            steps=s["solver"]["steps"],
            wall_seconds=wall,
            message=s["stop_reason"],
        )
    return _frame(rows, "sweep") if as_frame else rows


def _frame(rows: List[Dict[str, Any]], what: str) -> "pandas.DataFrame":
    """``rows`` as a pandas DataFrame, for ``what(as_frame=True)``."""
    try:
        import pandas
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(f"{what}(as_frame=True) needs pandas: pip install pandas") from e
    return pandas.DataFrame(rows)


@overload
def compare(
    scenario: Scenario,
    laws: Sequence[str],
    progress: bool = False,
    as_frame: Literal[False] = False,
) -> List[Dict[str, Any]]: ...


@overload
def compare(
    scenario: Scenario,
    laws: Sequence[str],
    progress: bool = False,
    *,
    as_frame: Literal[True],
) -> "pandas.DataFrame": ...


def compare(
    scenario: Scenario,
    laws: Sequence[str],
    progress: bool = False,
    as_frame: bool = False,
) -> Any:
    """Runs ``scenario`` under each of ``laws`` (``"state"``, ``"consensus-gradient"``,
    ``"consensus-gradient:cascade"``, …) and returns one dict per law with the columns of
    ``nashflow compare --laws``'s ``laws.json``: ``law``, ``outcome`` (``"converged"``,
    ``"wrong point"``, ``"diverged"``, ``"not settled"`` or an early stop's kind),
    ``stop_kind``, ``final_relative_distance``, ``settling_time``, ``convergence_rate``,
    ``spectral_abscissa`` (from :meth:`Scenario.check`'s local picture),
    ``rest_distance`` and ``distributed`` (false for ``"gradient-play"``, the
    full-information reference, which reads every player's true decision). Each law reads its own keys of ``[algorithm]`` and leaves the others
    out. With ``as_frame``, a pandas DataFrame.
    """
    if isinstance(laws, str):
        raise TypeError(
            f"compare: laws is a sequence of law names, not one string: laws=[{laws!r}]"
        )
    if not laws:
        raise ValueError("compare: give at least one law")
    if len(laws) > MAX_LAWS:
        raise ValueError(f"compare: {len(laws)} laws, above the limit of {MAX_LAWS}")
    natives = [scenario._native.for_law(law) for law in laws]
    _distinct_laws(list(laws), [native.law_label() for native in natives])
    rows: List[Dict[str, Any]] = [json.loads(n.law_row(progress)) for n in natives]
    return _frame(rows, "compare") if as_frame else rows


#: The most laws one :func:`compare` runs (as ``nashflow compare --laws``).
MAX_LAWS = 32


#: The most points one sweep runs (as ``nashflow sweep``).
MAX_POINTS = 10_000_000

#: The most threads a sweep runs on (as ``nashflow sweep --jobs``).
MAX_JOBS = 256
