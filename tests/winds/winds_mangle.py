"""Damage a file at random (shared by the fuzz and API tests; a module of its own, not a conftest)."""

from __future__ import annotations

import random


def mangle(data: bytes, rng: random.Random) -> bytes:
    """Up to six flips, cuts and insertions at random places."""
    out = bytearray(data)
    for _ in range(rng.randint(1, 6)):
        at = rng.randrange(len(out))
        kind = rng.choice(["flip", "cut", "insert"])
        if kind == "flip":
            out[at] = rng.choice(b" -.9x\n,\x00")
        elif kind == "cut":
            del out[at : at + rng.randint(1, 400)]
        else:
            out[at:at] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 20)))
        if not out:
            break
    return bytes(out)
