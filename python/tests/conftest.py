"""Shared inputs of the moment_servo tests."""

import json
import pathlib

import pytest

DATA = pathlib.Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def rust_values():
    """The values the Rust crates compute (tests/fixture.rs writes them)."""
    return json.loads((DATA / "rust_values.json").read_text())
