import json
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def root():
    return ROOT


@pytest.fixture(scope="session")
def rust_fixtures():
    """Numbers computed by the Rust crates (tests/tests/python_fixtures.rs checks that they still are)."""
    return json.loads((ROOT / "python/tests/data/rust_fixtures.json").read_text())
