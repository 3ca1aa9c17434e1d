"""Fuzzing the blackboard's decoders: record envelopes, batches, blob records, through both
decode paths (general and fixed-layout). Any input gives a decoded sample or a RecordError
with a reason the blackboard counts, never another exception; a huge declared size costs
nothing (msgpack refuses it against the limits before allocating)."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from blackboard import codec
from tests.fuzz import samples
from tests.fuzz.mutate import damaged, feed, huge_headers, packed, values

REASONS = {
    "garbage",
    "truncated",
    "envelope",
    "version",
    "not_finite",
    "type",
    "array",
    "too_large",
    "covariance",
}
RECORD, BATCH = samples.record(), samples.batch()
ATT, BLOB = samples.blob()


def check(payload: bytes, attachment: bytes | None = None) -> None:
    """Both decode paths agree: the same entries, or a RecordError with a known reason."""
    dec = codec.SampleDecoder()
    dec.decode("k", RECORD, None)  # the fast path knows a writer prefix for this slot
    outs = []
    for fn in (
        lambda: codec.decode_sample(payload, attachment),
        lambda: dec.decode("k", payload, attachment),
    ):
        try:
            w, inc, born, ch, entries, errors = fn()
        except codec.RecordError as exc:
            assert exc.reason in REASONS, exc.reason
            outs.append(("rejected", exc.reason))
            continue
        assert isinstance(w, str) and isinstance(inc, int) and ch in (0, 1, 2)
        for e in errors:
            assert e.reason in REASONS
        outs.append(("ok", [(s, t) for s, t, _ in entries], len(errors)))
    assert outs[0][0] == outs[1][0], outs


@given(damaged(RECORD))
def test_damaged_records(data):
    feed("record")
    check(data)


@given(damaged(BATCH))
def test_damaged_batches(data):
    feed("batch")
    check(data)


@given(damaged(ATT), damaged(BLOB))
def test_damaged_blob_records(att, payload):
    feed("blob")
    check(payload, att)


@given(st.binary(max_size=512))
def test_random_bytes(data):
    feed("random bytes")
    check(data)
    check(data, data[:64])


@given(huge_headers())
def test_huge_declared_sizes(data):
    feed("huge headers")
    check(data)
    check(RECORD[:-5] + data)


@given(values())
def test_type_confused_envelopes(v):
    """Envelope- and batch-shaped arrays with any values in any field."""
    feed("type-confused envelope")
    env = [1, "dacle", 12345, 1.7e9, 1, 1.7e9, 0, v]
    check(packed(env))
    check(packed([1, v, v, v, 0, [[1, 1.7e9, v], v]]))
    check(packed(v))
