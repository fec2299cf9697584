"""riotlog.mcap.crc: the CRC-32 that MCAP's checksums use, whichever library computes it."""

from __future__ import annotations

import zlib

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from riotlog.mcap import crc


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=5000), st.binary(max_size=300), st.integers(0, 2**32 - 1))
def test_crc32_is_zlibs_for_any_bytes_and_running_value(data, more, start):
    assert crc.crc32(data) == zlib.crc32(data)
    assert crc.crc32(more, crc.crc32(data)) == zlib.crc32(data + more)
    assert crc.crc32(data, start) == zlib.crc32(data, start)


def test_crc32_reads_numpy_arrays_and_memoryviews_as_their_bytes():
    a = np.random.default_rng(0).integers(0, 256, 3_000_000, dtype=np.uint8)
    assert crc.crc32(a) == zlib.crc32(a.tobytes())
    view = memoryview(a)[17:]
    assert crc.crc32(view) == zlib.crc32(a[17:].tobytes())
