"""Shared fixtures: the repository root and the `aerodash` binary the comparisons run."""

import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture
def root() -> pathlib.Path:
    return ROOT


@pytest.fixture
def aerodash_bin() -> str:
    """`$AERODASH_BIN`, else target/release/aerodash or target/debug/aerodash, whichever is newer."""
    given = os.environ.get("AERODASH_BIN")
    if given:
        return given
    found = [p for p in (ROOT / "target/release/aerodash", ROOT / "target/debug/aerodash") if p.is_file()]
    if not found:
        pytest.fail("no aerodash binary: build it (cargo build --release) or set AERODASH_BIN")
    return str(max(found, key=lambda p: p.stat().st_mtime))
