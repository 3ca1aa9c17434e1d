"""Input damage shared by the fuzz tests: corrupt, truncate, extend and type-confuse."""

from __future__ import annotations

from typing import Any

import msgpack
from hypothesis import strategies as st

from tests.fuzz.conftest import INPUTS


def feed(decoder: str) -> None:
    INPUTS[decoder] += 1


@st.composite
def damaged(draw: st.DrawFn, seed: bytes) -> bytes:
    """``seed`` with a few of: flipped bytes, a cut, inserted bytes, a repeated tail."""
    data = bytearray(seed)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["flip", "cut", "insert", "repeat", "set"]))
        if not data:
            data += draw(st.binary(min_size=1, max_size=8))
            continue
        i = draw(st.integers(0, len(data) - 1))
        if op == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "cut":
            del data[i:]
        elif op == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=16))
        elif op == "repeat":
            data += data[i:][:4096] * draw(st.integers(1, 3))
        else:  # an interesting byte: msgpack headers that claim huge sizes
            data[i] = draw(st.sampled_from([0xC4, 0xC5, 0xC6, 0xDC, 0xDD, 0xDE, 0xDF, 0xFF, 0]))
    return bytes(data)


def huge_headers() -> st.SearchStrategy[bytes]:
    """msgpack containers and strings whose headers claim up to 4 Gi elements or bytes."""
    n = st.integers(0, 2**32 - 1).map(lambda v: v.to_bytes(4, "big"))
    return st.builds(
        lambda tag, size, tail: tag + size + tail,
        st.sampled_from([b"\xdd", b"\xdf", b"\xc6", b"\xdb", b"\xc9"]),
        n,
        st.binary(max_size=32),
    )


def values(depth: int = 3) -> st.SearchStrategy[Any]:
    """Anything msgpack can carry (type confusion for decoders of structured values)."""
    leaf = st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(2**63), 2**64 - 1),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=20),
        st.binary(max_size=20),
    )
    return st.recursive(
        leaf,
        lambda inner: st.one_of(
            st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=5)
        ),
        max_leaves=12 if depth else 1,
    )


@st.composite
def confused(draw: st.DrawFn, valid: dict[str, Any]) -> Any:
    """``valid`` with some fields replaced by values of another type, removed or added, or a
    whole other value instead of the mapping."""
    if draw(st.integers(0, 9)) == 0:
        return draw(values())
    d = dict(valid)
    keys = list(d)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["replace", "drop", "add", "nest"]))
        if op == "add" or not keys:
            d[draw(st.text(max_size=8))] = draw(values())
            continue
        k = draw(st.sampled_from(keys))
        if op == "replace":
            d[k] = draw(values())
        elif op == "drop":
            d.pop(k, None)
        elif isinstance(d.get(k), dict):
            d[k] = draw(confused(d[k]))
        elif isinstance(d.get(k), list) and d[k]:
            d[k] = [*d[k][:-1], draw(values())]
    return d


def packed(obj: Any) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)
