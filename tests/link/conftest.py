"""Fixtures of the ground-station link tests."""
from __future__ import annotations

import pytest

from tests.link.gcs_harness import LinkBench


@pytest.fixture
def bench():
    """A connected ``LinkBench`` (the vehicle's link in process, a pymavlink ground station over real UDP)."""
    b = LinkBench()
    b.connect()
    yield b
    b.close()
