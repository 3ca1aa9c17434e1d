"""The record codec, in one import: values, the envelope and the fixed-layout fast path.

The codec lives in three rooms, each with one job:

- :mod:`blackboard.values` -- what a value may be, numpy arrays as msgpack ext type 1, and the
  generic checks (types, finite numbers, sizes within :class:`Limits`, array shapes);
- :mod:`blackboard.envelope` -- the general path: a record's 8-element envelope, a batch's
  6-element one and a blob's attachment, encoded and decoded with every field checked;
- :mod:`blackboard.fixedlayout` -- the one layout our writers use, packed and read with one
  ``struct`` call (:class:`SampleDecoder`), falling back on the general path.

The wire format is documented for other languages in ``docs/blackboard.md``.
"""

from __future__ import annotations

from blackboard.envelope import (
    ENVELOPE_VERSION,
    Envelope,
    decode,
    decode_fields,
    decode_sample,
    encode,
    new_packer,
    pack_checked,
)
from blackboard.envelope import check_entry as _entry  # noqa: F401 (tests compare with it)
from blackboard.errors import RecordError
from blackboard.fixedlayout import (
    SampleDecoder,
    array_header,
    pack_batch_prefix,
    pack_blob_head,
    pack_head,
    record_prefix,
)
from blackboard.values import (
    ALLOWED_DTYPES,
    DEFAULT_LIMITS,
    EXT_NDARRAY,
    INT_MIN,
    UINT_MAX,
    Limits,
    validate_value,
)

__all__ = [
    "ALLOWED_DTYPES",
    "DEFAULT_LIMITS",
    "ENVELOPE_VERSION",
    "EXT_NDARRAY",
    "INT_MIN",
    "UINT_MAX",
    "Envelope",
    "Limits",
    "RecordError",
    "SampleDecoder",
    "array_header",
    "decode",
    "decode_fields",
    "decode_sample",
    "encode",
    "new_packer",
    "pack_batch_prefix",
    "pack_blob_head",
    "pack_checked",
    "pack_head",
    "record_prefix",
    "validate_value",
]
