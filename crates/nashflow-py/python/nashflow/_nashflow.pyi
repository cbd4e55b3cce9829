"""Type stubs of the native module ``nashflow._nashflow`` (private: use ``nashflow``)."""

from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np
import numpy.typing as npt

__version__: str
_SWEEP_COLUMNS: List[str]

class ScenarioError(ValueError):
    """A scenario that cannot be used."""

    key: Optional[str]
    """The dotted key of the (first) error, e.g. ``"game.cost.c[1]"``, when known."""
    line: Optional[int]
    """Its 1-based line in the scenario text, when known."""

class RunError(RuntimeError):
    """A run that could not start, or that stopped before t_end."""

class _PythonGame:
    def __init__(
        self,
        players: int,
        dim: int,
        gradient: Callable[[int, npt.NDArray[np.float64]], Any],
        cost: Optional[Callable[[int, npt.NDArray[np.float64]], float]] = None,
    ) -> None: ...
    @property
    def calls(self) -> int: ...

class _Scenario:
    @staticmethod
    def load(path: str) -> _Scenario: ...
    @staticmethod
    def from_toml(text: str) -> _Scenario: ...
    @staticmethod
    def from_dict(sections: Dict[str, Any]) -> _Scenario: ...
    def to_toml(self) -> str: ...
    def set(self, changes: List[Tuple[str, Any]]) -> _Scenario: ...
    def with_game(self, game: _PythonGame) -> _Scenario: ...
    @property
    def name(self) -> str: ...
    @property
    def players(self) -> int: ...
    @property
    def dim(self) -> int: ...
    @property
    def order(self) -> int: ...
    @property
    def algorithm(self) -> str: ...
    @property
    def t_end(self) -> float: ...
    def equilibrium(self) -> npt.NDArray[np.float64]: ...
    def run(self, progress: bool) -> Dict[str, Any]: ...
    def check(self, run: bool, region: float, limits: bool) -> str: ...

def _run_many(
    scenarios: List[_Scenario], jobs: int
) -> List[Tuple[Optional[str], Optional[str], float]]: ...
