"""The byte mutations of the fuzz tests (python/tests/test_robustness.py) and the fuzz
benchmark (bench/run.py `fuzz`): one implementation, so both count the same cases."""

from __future__ import annotations


def mutate(data: bytes, cuts: list[tuple[int, int, int]]) -> bytes:
    """`data` with each `(kind, at, value)` applied in turn at `at` modulo its length: kind 0
    flips the bits `value` (1 if 0) of a byte, 1 cuts the rest off, 2 inserts 1–7 copies of
    byte `value`, 3 deletes 1–16 bytes."""
    b = bytearray(data)
    for kind, at, val in cuts:
        if not b:
            break
        i = at % len(b)
        if kind == 0:
            b[i] ^= val or 1
        elif kind == 1:
            del b[i:]
        elif kind == 2:
            b[i:i] = bytes([val]) * (1 + val % 7)
        else:
            del b[i:i + 1 + val % 16]
    return bytes(b)
