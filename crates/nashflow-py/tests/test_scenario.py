"""Scenarios from Python: building, changing, the attributes, and bad input."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import nashflow as nf
from conftest import CORPUS, SCENARIOS

EX2 = SCENARIOS / "paper-example2-state.toml"


def test_attributes() -> None:
    s = nf.Scenario.load(EX2)
    assert (s.name, s.players, s.dim, s.order, s.algorithm, s.t_end) == (
        "paper-example2-state", 6, 1, 4, "state", 1000.0,
    )
    o = nf.Scenario.load(SCENARIOS / "paper-example1-output.toml")
    assert (o.players, o.dim, o.order, o.algorithm) == (10, 2, 2, "output")
    assert "6 players" in repr(s)


def test_equilibrium_is_a_zero_of_the_pseudo_gradient() -> None:
    # Example 2's market: ∇_i J_i = b_i + 2 c_i P_i − (p0 − p1 ΣP) + p1 P_i (closed form)
    tomllib = pytest.importorskip("tomllib")
    game = tomllib.loads(EX2.read_text())["game"]
    b, c = np.array(game["cost"]["b"]), np.array(game["cost"]["c"])
    p0, p1 = game["price"]["p0"], game["price"]["p1"]
    x = nf.Scenario.load(EX2).equilibrium()
    assert x.shape == (6, 1)
    p = x[:, 0]
    grad = b + 2 * c * p - (p0 - p1 * p.sum()) + p1 * p
    assert np.max(np.abs(grad)) < 1e-8


def test_set_returns_a_new_scenario_and_keeps_the_old() -> None:
    s = nf.Scenario.load(EX2)
    t = s.set("algorithm.eps", 10.0).set({"simulation.t_end": 50, "simulation.solver": "bdf"})
    assert s.to_toml() != t.to_toml()
    assert "eps = 20.0" in s.to_toml() and "eps = 10.0" in t.to_toml()
    assert t.t_end == 50.0
    assert t.run().summary["solver"]["method"] == "bdf"


def test_to_toml_round_trips() -> None:
    s = nf.Scenario.load(EX2)
    again = nf.Scenario.from_toml(s.to_toml())
    assert again.to_toml() == s.to_toml()


def test_from_dict_equals_the_file() -> None:
    tomllib = pytest.importorskip("tomllib")
    sections = tomllib.loads(EX2.read_text())
    assert nf.Scenario.from_dict(sections).to_toml() == nf.Scenario.load(EX2).to_toml()
    # numpy values are taken as plain numbers and lists
    sections["initial"]["x"] = np.array(sections["initial"]["x"])
    sections["algorithm"]["eps"] = np.float64(20.0)
    assert nf.Scenario.from_dict(sections).to_toml() == nf.Scenario.load(EX2).to_toml()


def test_from_dict_refuses_what_toml_cannot_hold() -> None:
    with pytest.raises(TypeError, match="scenario.name"):
        nf.Scenario.from_dict({"scenario": {"name": object()}})
    with pytest.raises(TypeError, match="key must be a str"):
        nf.Scenario.from_dict({1: {}})
    deep: dict[str, object] = {}
    cur = deep
    for _ in range(100):
        cur["a"] = {}
        cur = cur["a"]  # type: ignore[assignment]
    with pytest.raises(ValueError, match="nested deeper"):
        nf.Scenario.from_dict(deep)


def test_set_errors_name_the_key() -> None:
    s = nf.Scenario.load(EX2)
    with pytest.raises(nf.ScenarioError) as e:
        s.set("algorithm.eps", -1.0)
    assert e.value.key == "algorithm.eps"
    assert isinstance(e.value, ValueError)
    with pytest.raises(nf.ScenarioError) as e:
        s.set("algorithm.eps", float("nan"))
    assert e.value.key == "algorithm.eps"
    with pytest.raises(nf.ScenarioError) as e:
        s.set("graph.nodes", 7)
    assert e.value.key is not None and e.value.key.startswith("game")
    with pytest.raises(nf.ScenarioError, match="unknown field"):
        s.set("algorithm.epsilon", 1.0)
    with pytest.raises(ValueError, match="64 bits"):
        s.set("graph.nodes", 2**70)
    # keys that only fit together are set together
    ring = nf.Scenario.load(SCENARIOS / "ring-10-state.toml")
    with pytest.raises(nf.ScenarioError):
        ring.set("graph.nodes", 12)
    assert ring.set({"graph.nodes": 12, "game.players": 12}).players == 12
    with pytest.raises(TypeError, match="value is missing"):
        s.set("algorithm.eps")  # type: ignore[call-overload]


def corpus_cases() -> list[tuple[Path, int, str]]:
    cases = []
    for path in sorted(CORPUS.glob("*.toml")):
        head = path.read_bytes().decode("utf-8", "replace").splitlines()
        code = int(head[0].removeprefix("# expect-exit:").strip())
        fragment = head[1].removeprefix("# expect-message:").strip()
        cases.append((path, code, fragment))
    return cases


KEY = re.compile(r"^[a-z_]+(\.[a-z_0-9]+|\[\d+\])+$")


@pytest.mark.parametrize("path,code,fragment", corpus_cases(), ids=lambda v: getattr(v, "stem", None))
def test_corpus_raises_like_the_tool(path: Path, code: int, fragment: str) -> None:
    """Every file of the CLI's hostile-input corpus: exit 2 is a ScenarioError (from load,
    or from run for a game without an equilibrium) whose message holds the CLI's fragment,
    and whose key is the fragment when the fragment is a key; exit 1 is a Result that
    stopped early. None crashes the interpreter."""
    if code == 2:
        with pytest.raises(nf.ScenarioError) as e:
            nf.Scenario.load(path).run()
        assert fragment in str(e.value)
        if KEY.match(fragment):
            key = e.value.key
            assert key is not None, str(e.value)
            assert key == fragment or key.startswith((fragment + ".", fragment + "[")), (
                key, str(e.value),
            )
        if "TOML parse error at line" in str(e.value):
            line = int(re.search(r"at line (\d+)", str(e.value)).group(1))
            assert e.value.line == line
    else:
        r = nf.Scenario.load(path).run()
        assert not r.ok and r.summary["stop_kind"] != "finished"
        assert fragment in str(r.summary.get("hint", "")) + r.summary["stop_reason"]
        with pytest.raises(nf.RunError, match="stopped early"):
            r.raise_for_status()


def test_corpus_has_keys_to_check() -> None:
    keyed = [c for c in corpus_cases() if c[1] == 2 and KEY.match(c[2])]
    assert len(keyed) >= 10


def test_lines_point_into_the_file() -> None:
    with pytest.raises(nf.ScenarioError) as e:
        nf.Scenario.load(CORPUS / "market-negative-c.toml")
    assert e.value.key == "game.cost.c[1]"
    line = e.value.line
    assert line is not None
    assert "cost = " in (CORPUS / "market-negative-c.toml").read_text().splitlines()[line - 1]
    with pytest.raises(nf.ScenarioError) as e:
        nf.Scenario.load(CORPUS / "type-gain-string.toml")
    assert (e.value.key, e.value.line) == ("algorithm.alpha1", 36)


def test_missing_file() -> None:
    with pytest.raises(nf.ScenarioError, match="cannot read") as e:
        nf.Scenario.load("/nonexistent/scenario.toml")
    assert e.value.key is None and e.value.line is None
