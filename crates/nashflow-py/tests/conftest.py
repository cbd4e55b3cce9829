"""Shared fixtures: the repository, the shipped scenarios and the `nashflow` tool the
bindings are compared with (built by `cargo build --release`, or named by NASHFLOW_BIN)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
SCENARIOS = REPO / "scenarios"
CORPUS = REPO / "tests" / "bad-scenarios"


def cli_path() -> Path:
    named = os.environ.get("NASHFLOW_BIN")
    path = Path(named) if named else REPO / "target" / "release" / "nashflow"
    if not path.is_file():
        raise RuntimeError(
            f"the nashflow tool is not at {path}: run `cargo build --release -p nashflow-cli` "
            "or set NASHFLOW_BIN"
        )
    return path


@pytest.fixture(scope="session")
def cli() -> Path:
    return cli_path()


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(cli_path()), *args], capture_output=True, text=True, check=False, timeout=600
    )
