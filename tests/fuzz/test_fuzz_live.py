"""Fuzzed samples on a live blackboard: the reader counts every sample the codec refuses in
``stats()["rejected"]`` (each reason's counter moves by at least the samples refused for it;
batch entries refused one by one add to it), a registered
message validator counts type-confused values as ``validator``, and the watch keeps delivering
the next good record: nothing crashes its thread."""

from __future__ import annotations

import time
from collections import Counter

from hypothesis import given, settings
from hypothesis import strategies as st

from blackboard import Mesh, codec
from comets_core.messages import Pose
from tests.blackboard.helpers import raw_record, wait_for
from tests.fuzz import samples
from tests.fuzz.conftest import EXAMPLES
from tests.fuzz.mutate import confused, damaged, feed

#: Samples per example, and examples: each example draws one list of N samples, and a long
#: run asks for more examples rather than longer lists. A list of 1000 damaged records no
#: longer fits Hypothesis's buffer (459 of 459 tries were "too large to finish generating").
N = 75
RUNS = max(1, EXAMPLES // (2 * N))


def expected_reason(payload: bytes) -> str | None:
    try:
        codec.decode_sample(payload, None)
    except codec.RecordError as exc:
        return exc.reason
    return None


@settings(max_examples=RUNS)
@given(
    st.lists(
        st.one_of(damaged(samples.record()), damaged(samples.batch()), st.binary(max_size=64)),
        min_size=N,
        max_size=N,
    )
)
def test_rejections_are_counted_and_the_watch_lives(payloads):
    with Mesh("fuzzlive") as mesh:
        reader = mesh.node("reader")
        got = []
        reader.watch("fuzz/*", lambda rec: got.append(rec))
        raw = mesh.node("raw-src").session
        want: Counter[str] = Counter()
        for i, p in enumerate(payloads):
            feed("live sample")
            key = f"comets/fuzzlive/fuzz/k{i}"  # one slot each: no replay/ordering effects
            reason = expected_reason(p)
            if reason is not None:
                want[reason] += 1
            raw.put(key, p)
        raw.put("comets/fuzzlive/fuzz/last", raw_record({"ok": True}, writer="fuzzer", seq=1))
        assert wait_for(lambda: any(r.key == "fuzz/last" for r in got), timeout=20)
        time.sleep(0.2)
        rejected = reader.stats()["rejected"]
        for reason, n in want.items():
            assert rejected.get(reason, 0) >= n, (reason, n, rejected)
        assert sum(rejected.values()) >= sum(want.values())


@settings(max_examples=RUNS)
@given(st.lists(confused(samples.pose().to_dict()), min_size=N, max_size=N))
def test_type_confused_messages_are_counted_by_the_validator(values):
    with Mesh("fuzzval") as mesh:
        reader = mesh.node("reader")
        reader.register_validator("uav/*/pose", Pose.from_dict)
        got = []
        reader.watch("uav/*/pose", lambda rec: got.append(rec))
        raw = mesh.node("raw-src").session
        bad = 0
        for i, v in enumerate(values):
            feed("live message")
            try:
                data = raw_record(v, writer="fuzzer", validate=True)
            except (codec.RecordError, TypeError, ValueError, OverflowError):
                continue  # the codec would refuse it on the wire too
            try:
                Pose.from_dict(codec.decode(data).value)
            except ValueError:
                bad += 1
            raw.put(f"comets/fuzzval/uav/u{i}/pose", data)
        good = raw_record(samples.pose().to_dict(), writer="fuzzer")
        raw.put("comets/fuzzval/uav/last/pose", good)
        assert wait_for(lambda: any(r.key == "uav/last/pose" for r in got), timeout=20)
        time.sleep(0.2)
        assert reader.stats()["rejected"].get("validator", 0) >= bad > 0
