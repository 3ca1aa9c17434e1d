"""Fuzzing every message type's ``from_dict`` (comets_core/messages.py) with type-confused,
missing, extra and nested-damaged fields: a message or a MessageError, nothing else. Values
first go through the codec (as on the wire), so arrays arrive as the blackboard delivers them."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from blackboard import codec
from comets_core.messages import MessageError
from tests.fuzz import samples
from tests.fuzz.conftest import EXAMPLES
from tests.fuzz.mutate import confused, feed

MESSAGES = samples.all_messages()


def wire(value):
    """``value`` as a reader gets it: encoded in a record, decoded (None if the codec refuses:
    then the message decoder never sees it)."""
    try:
        data = codec.encode(
            writer="w", incarnation=1, born=1.0, seq=1, timestamp=1.0, channel=0, value=value
        )
        return codec.decode(data).value
    except (codec.RecordError, TypeError, ValueError, OverflowError):
        return None


@pytest.mark.parametrize("name", sorted(MESSAGES))
@settings(max_examples=max(20, EXAMPLES // 4))  # 11 decoders, each example builds a message
@given(data=st.data())
def test_message_decoders(name, data):
    cls, valid = MESSAGES[name]
    value = wire(data.draw(confused(valid)))
    feed(f"message {name}")
    if value is None:
        return
    try:
        cls.from_dict(value)
    except MessageError as exc:
        assert str(exc)  # says what was wrong
