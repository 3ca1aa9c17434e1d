"""Codec: envelope round trip, numpy arrays, and every rejection reason."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from blackboard.codec import Limits, RecordError, decode, encode, validate_value


def _enc(value, **kw):
    args = dict(writer="w", incarnation=1, born=1.0, seq=1, timestamp=2.0, channel=0)
    args.update(kw)
    return encode(value=value, **args)


def test_round_trip_plain_and_numpy():
    value = {
        "a": 1,
        "b": [1.5, "x", None, True, b"\x00\x01"],
        "img": np.arange(12, dtype=np.uint8).reshape(3, 4),
        "cov": np.diag([1.0, 2.0, 3.0]),
        "pos_cov": [[2.0, 0.5], [0.5, 1.0]],
        "m": {"f32": np.ones(5, dtype=np.float32)},
    }
    env = decode(_enc(value, seq=3, channel=2))
    assert env.writer == "w" and env.seq == 3 and env.channel == 2
    assert env.value["b"] == [1.5, "x", None, True, b"\x00\x01"]
    img = env.value["img"]
    assert img.dtype == np.uint8 and img.shape == (3, 4)
    np.testing.assert_array_equal(img, value["img"])
    assert env.value["m"]["f32"].dtype == np.float32
    np.testing.assert_array_equal(env.value["cov"], value["cov"])


def test_numpy_scalars_and_tuples_encode_as_plain():
    env = decode(_enc({"x": np.float64(2.5), "n": np.int32(4), "t": (1, 2)}))
    assert env.value == {"x": 2.5, "n": 4, "t": [1, 2]}


@pytest.mark.parametrize(
    "value, reason",
    [
        ({"x": math.nan}, "not_finite"),
        ({"x": [1.0, math.inf]}, "not_finite"),
        ({"x": np.array([1.0, np.nan])}, "not_finite"),
        ({"cov": [[1.0, 2.0], [2.0, 1.0]]}, "covariance"),  # symmetric, not PD
        ({"cov": [[1.0, 0.1], [0.0, 1.0]]}, "covariance"),  # not symmetric
        ({"pose_cov": np.ones((2, 3))}, "covariance"),  # not square
        ({1: "x"}, "type"),
        ({"x": object()}, "type"),
        ({"x": np.array(["a"])}, "array"),
    ],
)
def test_bad_values_rejected_on_encode(value, reason):
    with pytest.raises(RecordError) as err:
        _enc(value)
    assert err.value.reason == reason
    assert isinstance(err.value, ValueError)


def test_bad_values_rejected_on_decode():
    # bypass encode-side validation to craft what a faulty remote writer would send
    data = _enc({"x": math.nan, "cov": np.eye(2)}, validate=False)
    with pytest.raises(RecordError) as err:
        decode(data)
    assert err.value.reason == "not_finite"
    data = _enc({"cov": -np.eye(3)}, validate=False)
    with pytest.raises(RecordError) as err:
        decode(data)
    assert err.value.reason == "covariance"
    assert "value.cov" in str(err.value)


def test_garbage_truncated_and_envelope_errors():
    good = _enc({"x": list(range(50))})
    with pytest.raises(RecordError) as err:
        decode(good[: len(good) // 2])
    assert err.value.reason == "truncated"
    with pytest.raises(RecordError) as err:
        decode(b"\xc1\xc1\xc1 garbage")
    assert err.value.reason == "garbage"
    with pytest.raises(RecordError) as err:
        decode(good + b"\x00")
    assert err.value.reason == "garbage"
    with pytest.raises(RecordError) as err:
        decode(msgpack.packb([1, 2, 3]))
    assert err.value.reason == "envelope"
    with pytest.raises(RecordError) as err:
        decode(msgpack.packb({"v": 1, "w": "x"}))
    assert err.value.reason == "envelope"
    env = msgpack.unpackb(good)
    with pytest.raises(RecordError) as err:
        decode(msgpack.packb([99, *env[1:]]))
    assert err.value.reason == "version"
    for n, bad in ((1, ""), (2, "x"), (4, 0), (5, float("nan")), (6, 5)):
        broken = list(env)
        broken[n] = bad
        with pytest.raises(RecordError) as err:
            decode(msgpack.packb(broken))
        assert err.value.reason == "envelope", (n, bad)


def test_array_shape_mismatch_rejected():
    bad_inner = msgpack.packb(["<f8", [3, 3], b"\x00" * 8], use_bin_type=True)
    env = [1, "x", 1, 1.0, 1, 1.0, 0, msgpack.ExtType(1, bad_inner)]
    with pytest.raises(RecordError) as err:
        decode(msgpack.packb(env, use_bin_type=True))
    assert err.value.reason == "array"


def test_size_limits():
    small = Limits(max_record_bytes=1000, max_depth=4)
    with pytest.raises(RecordError) as err:
        encode(
            writer="w", incarnation=1, born=1.0, seq=1, timestamp=1.0, channel=0,
            value=b"x" * 2000, limits=small,
        )  # fmt: skip
    assert err.value.reason == "too_large"
    with pytest.raises(RecordError) as err:
        validate_value([[[[[[1]]]]]], small)
    assert err.value.reason == "too_large"
    with pytest.raises(RecordError) as err:
        decode(_enc(b"x" * 2000), small)
    assert err.value.reason == "too_large"


values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**63 - 1)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=20)
    | st.binary(max_size=20),
    lambda children: (
        st.lists(children, max_size=5)
        | st.dictionaries(st.text(max_size=8).filter(lambda k: not k.endswith("cov")), children)
    ),
    max_leaves=20,
)


@settings(max_examples=200, deadline=None)
@given(values)
def test_round_trip_property(value):
    assert decode(_enc(value)).value == value


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_never_crash(data):
    try:
        decode(data)
    except RecordError as exc:
        assert exc.reason
