"""Codec: envelope round trip, numpy arrays, and every rejection reason."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from blackboard import codec
from blackboard.codec import (
    Limits,
    RecordError,
    SampleDecoder,
    decode,
    decode_sample,
    encode,
    new_packer,
    pack_blob_head,
    pack_head,
    record_prefix,
    validate_value,
)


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


@pytest.mark.parametrize(
    "value, reason, field",
    [
        ({"a": [{"b": math.nan}]}, "not_finite", "value.a[0].b"),
        ({"pos": [1.0, math.inf, 2.0]}, "not_finite", "value.pos[1]"),  # a list of numbers
        ({"ids": [1, 2, 2**64]}, "too_large", "value.ids[2]"),
        ({"mix": [1, 2.5, "s", math.nan]}, "not_finite", "value.mix[3]"),
        ([[1.0, 2.0], [3.0, -math.inf]], "not_finite", "value[1][1]"),
        ({"k": {3: 1}}, "type", "value.k"),
    ],
)
def test_rejections_name_the_field(value, reason, field):
    with pytest.raises(RecordError) as err:
        validate_value(value)
    assert err.value.reason == reason
    assert err.value.detail.startswith(f"{field}: ")


@settings(max_examples=300, deadline=None)
@given(st.lists(st.one_of(st.floats(), st.integers(-(2**70), 2**70), st.booleans()), max_size=6))
def test_a_list_of_numbers_is_checked_like_its_elements(items):
    """The one-go check of a list of numbers agrees with checking each element alone."""

    def ok(v):
        try:
            validate_value(v)
        except RecordError:
            return False
        return True

    assert ok(items) == all(ok(x) for x in items)


def test_bad_values_rejected_on_decode():
    # bypass encode-side validation to craft what a faulty remote writer would send
    data = _enc({"x": math.nan, "cov": np.eye(2)}, validate=False)
    with pytest.raises(RecordError) as err:
        decode(data)
    assert err.value.reason == "not_finite"
    data = _enc({"k": {"deep": [1.0, {"x": math.inf}]}}, validate=False)
    with pytest.raises(RecordError) as err:
        decode(data)
    assert err.value.reason == "not_finite"
    assert "value.k.deep[1].x" in str(err.value)


def test_field_names_mean_nothing_to_the_codec():
    """What a ``cov`` must be is the application's (comets_core.validation), not the codec's."""
    for value in ({"cov": [[1.0, 2.0], [2.0, 1.0]]}, {"pose_cov": np.ones((2, 3))}):
        validate_value(value)
        assert decode(_enc(value)).value.keys() == value.keys()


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


# ------------------------------------------------------------------ fixed layout, SampleDecoder

_PREFIX = record_prefix("heliv", 123456789012, 1.7e9)


def _fixed(seq, t, ch, value):
    return pack_head(_PREFIX, seq, t, ch) + new_packer().pack(value)


def test_fixed_layout_is_plain_msgpack():
    rec = decode(_fixed(7, 1.8e9, 1, {"x": 1.5}))
    assert rec == ("heliv", 123456789012, 1.7e9, 7, 1.8e9, 1, {"x": 1.5})
    head = pack_blob_head(_PREFIX, 8, 1.8e9, 2)
    assert msgpack.unpackb(head) == [1, "heliv", 123456789012, 1.7e9, 8, 1.8e9, 2, None]
    with pytest.raises(ValueError):
        record_prefix("heliv", -1, 1.7e9)


def test_sample_decoder_fast_path_decodes_like_the_general_one():
    dec = SampleDecoder()
    first = _fixed(1, 1.8e9, 0, b"a")  # teaches the decoder the prefix
    assert dec.decode("k", first, None) == decode_sample(first, None)
    for value in (b"x" * 64, "text", 3, None, [1.0, 2.0], {"cov": np.eye(2)}):
        data = _fixed(2, 1.8e9 + 1, 0, value)
        got, want = dec.decode("k", data, None), decode_sample(data, None)
        assert got[:4] == want[:4] and len(got[4]) == 1
        assert got[4][0][:2] == want[4][0][:2]
        np.testing.assert_equal(got[4][0][2], want[4][0][2])
    blob = bytes(range(256)) * 20
    head = pack_blob_head(_PREFIX, 3, 1.8e9 + 2, 2)
    assert dec.decode("k", blob, head) == decode_sample(blob, head)
    assert dec.decode("k", blob, head)[4][0][2] is blob  # the payload, not a copy


@pytest.mark.parametrize(
    "data, attachment",
    [
        (pack_head(_PREFIX, 2, math.nan, 0) + b"\xc0", None),  # NaN time
        (pack_head(_PREFIX, 0, 1.8e9, 0) + b"\xc0", None),  # seq 0
        (pack_head(_PREFIX, 2, 1.8e9, 5) + b"\xc0", None),  # unknown channel
        (pack_head(_PREFIX, 2, 1.8e9, 0) + msgpack.packb(math.inf), None),  # infinite value
        (pack_head(_PREFIX, 2, 1.8e9, 0) + b"\xc4\x05ab", None),  # truncated bin
        (pack_head(_PREFIX, 2, 1.8e9, 0) + b"\xc0\xc0", None),  # trailing bytes
        (pack_head(_PREFIX, 2, 1.8e9, 0)[:-3], None),  # cut inside the head
        (b"blob", pack_blob_head(_PREFIX, 2, 1.8e9, 0)[:-1] + b"\x01"),  # value not nil
        (b"blob", pack_blob_head(_PREFIX, 2, math.inf, 0)),
    ],
)
def test_sample_decoder_rejects_what_the_general_path_rejects(data, attachment):
    dec = SampleDecoder()
    dec.decode("k", _fixed(1, 1.8e9, 0, 1), None)
    with pytest.raises(RecordError) as general:
        decode_sample(data, attachment)
    with pytest.raises(RecordError) as fast:
        dec.decode("k", data, attachment)
    assert fast.value.reason == general.value.reason


def test_sample_decoder_follows_a_new_writer():
    dec = SampleDecoder()
    dec.decode("k", _fixed(1, 1.8e9, 0, 1), None)
    other = record_prefix("marvin", 5, 1.75e9)
    data = pack_head(other, 1, 1.8e9, 0) + msgpack.packb(2)
    assert dec.decode("k", data, None)[:3] == ("marvin", 5, 1.75e9)
    assert dec.decode("k", pack_head(other, 2, 1.8e9, 0) + msgpack.packb(3), None)[4] == [
        (2, 1.8e9, 3)
    ]


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 60), st.integers(0, 255), st.integers(-3, 3), st.booleans())
def test_sample_decoder_agrees_with_general_path_on_damaged_records(at, byte, cut, blob):
    """Flip one byte and/or cut or extend a fixed-layout record: both paths say the same."""
    if blob:
        payload, att = b"p" * 100, bytearray(pack_blob_head(_PREFIX, 2, 1.8e9, 1))
        target = att
    else:
        payload, att = bytearray(_fixed(2, 1.8e9, 1, b"x" * 20)), None
        target = payload
    target[at % len(target)] = byte
    if cut < 0:
        del target[cut:]
    else:
        target.extend(b"\x00" * cut)
    payload, att = bytes(payload), None if att is None else bytes(att)
    dec = SampleDecoder()
    dec.decode("k", _fixed(1, 1.8e9, 1, 1), None)
    try:
        want = decode_sample(payload, att)
    except RecordError as exc:
        with pytest.raises(RecordError) as got:
            dec.decode("k", payload, att)
        assert got.value.reason == exc.reason
    else:
        assert dec.decode("k", payload, att) == want


_entry_values = st.one_of(
    st.binary(max_size=40),
    st.text(max_size=10),
    st.integers(-(2**63), 2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.none(),
    st.booleans(),
    st.lists(st.floats(allow_nan=True), max_size=3),
)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(-2, 40), st.one_of(st.floats(), st.integers(0, 5)), _entry_values),
        min_size=1,
        max_size=12,
    )
)
def test_batch_entries_checked_inline_as_by_the_full_check(entries):
    """decode_sample's inline check of common entries agrees with _entry on every entry."""
    small = Limits(max_bin_len=32, max_str_len=8)
    batch = msgpack.packb([1, "w", 5, 1.7e9, 0, [list(e) for e in entries]], use_bin_type=True)
    *_, out, errors = decode_sample(batch, None, small)
    want, reasons, last = [], [], 0
    for item in msgpack.unpackb(batch)[5]:
        try:
            entry = codec._entry(item, last, small)
        except RecordError as exc:
            reasons.append(exc.reason)
            continue
        want.append(entry)
        last = entry[0]
    assert [e[:2] for e in out] == [e[:2] for e in want]
    np.testing.assert_equal([e[2] for e in out], [e[2] for e in want])
    assert [e.reason for e in errors] == reasons
