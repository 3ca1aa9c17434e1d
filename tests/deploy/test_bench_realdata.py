"""``comets bench realdata`` without the shared data: rows skipped with a clear message."""

from __future__ import annotations

from benchmarks import bench_realdata


def test_rows_are_skipped_with_a_message_when_the_data_is_absent(
    tmp_path, monkeypatch, capsys
) -> None:
    monkeypatch.setattr(bench_realdata, "DATA", tmp_path / "no-such-folder")
    assert bench_realdata.run(quick=True) == []
    assert "not found" in capsys.readouterr().err


def test_stronger_view_is_identity_at_level_0_and_a_real_warp_above() -> None:
    import numpy as np

    np.testing.assert_allclose(bench_realdata.stronger_view(800, 640, 0), np.eye(3), atol=1e-12)
    assert np.abs(bench_realdata.stronger_view(800, 640, 2) - np.eye(3)).max() > 0.05
