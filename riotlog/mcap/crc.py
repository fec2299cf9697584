"""CRC-32 (the IEEE polynomial zlib's ``crc32`` computes, which MCAP's checksums use), by
ISA-L where it is installed: about 12x zlib's speed on this project's machines (27.8 against
2.2 GB/s), and every log written or read checksums each of its bytes once.

``crc32(data, value=0)``: the running CRC-32 of ``data`` continued from ``value``, as zlib's.
"""

from __future__ import annotations

try:
    from isal.isal_zlib import crc32
except ImportError:  # a platform without isal's wheels: the same numbers, slower
    from zlib import crc32

__all__ = ["crc32"]
