"""A real S3 server on 127.0.0.1 for the object-store tests: moto's server mode, started once
per test process by the starter ``riotlog bench scale`` uses, and a fresh bucket a test.
Without moto installed these tests fail: the object-store lake is part of the product
(``make install`` installs moto)."""

from __future__ import annotations

import itertools
import os

from riotlog.app import benchscale

_buckets = itertools.count()


class S3Server(benchscale.S3Server):
    """``moto_server`` on a free port of 127.0.0.1; ``env`` points a client at it."""

    def bucket(self, name: str | None = None) -> str:  # type: ignore[override]
        """A new, empty bucket (a fresh name unless given); its name."""
        return super().bucket(name or f"riotlog-test-{os.getpid()}-{next(_buckets)}")
