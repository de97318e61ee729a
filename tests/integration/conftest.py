"""Shared fixtures of the integration tests: a simulated bridge board on a real pseudo-terminal."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from wcnav_core.drive.boards import BridgeBoard


@pytest.fixture
def board() -> Iterator[BridgeBoard]:
    b = BridgeBoard()
    yield b
    b.close()
