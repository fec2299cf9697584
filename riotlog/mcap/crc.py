"""CRC-32 (the IEEE polynomial zlib's ``crc32`` computes, which MCAP's checksums use), by
ISA-L where it is installed: about 12x zlib's speed on this project's machines (27.8 against
2.2 GB/s), and every log written or read checksums each of its bytes once."""

from __future__ import annotations

import zlib

try:
    from isal.isal_zlib import crc32 as _crc32
except ImportError:  # a platform without isal's wheels: the same numbers, slower
    _crc32 = zlib.crc32


def crc32(data, value: int = 0) -> int:
    """zlib.crc32(data, value): the running CRC-32 of ``data`` continued from ``value``."""
    return _crc32(data, value)
