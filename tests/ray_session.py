"""One local Ray (2 CPUs) for the whole test session: starting Ray takes seconds, so every
test that needs it shares this one (imported explicitly by the tests)."""

from __future__ import annotations

import pytest

from engine import distributed

CPUS = 2


@pytest.fixture(scope="session")
def local_ray():
    ray = distributed.ray_module()
    started = not ray.is_initialized()
    info = distributed.connect(jobs=CPUS)
    yield info
    if started:
        ray.shutdown()
