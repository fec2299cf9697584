"""A local Ray cluster of two CPUs for the tests that spread work over it: started once a
test module (a start takes seconds), with the object-store server's settings in the
environment its workers get. Without Ray installed these tests fail: Ray is part of the
product (``make install`` installs it)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from riotlog import engine

CPUS = 2


@contextmanager
def local_cluster(env: dict[str, str]) -> Iterator[None]:
    """A running local cluster while the block runs: ``riotlog ... --ray`` in this process
    joins it instead of starting its own. ``env`` is set first, so its workers have it."""
    import ray

    patch = pytest.MonkeyPatch()
    for k, v in env.items():
        patch.setenv(k, v)
    try:
        assert engine.ray_init(engine.RAY_LOCAL, CPUS), "a Ray cluster was running already"
        try:
            yield
        finally:
            ray.shutdown()
    finally:
        patch.undo()
