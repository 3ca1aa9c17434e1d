"""Common fields of the segmentation model files (``.npz``): kind, detection settings, table."""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from aiip.binary import Correction
from aiip.characterization_table import CharacterizationTable

FORMAT_VERSION = 1


def common_arrays(
    kind: str,
    correction: Correction,
    min_area: int,
    characterization: CharacterizationTable | None,
    meta: dict,
) -> dict[str, np.ndarray]:
    out = {
        "kind": np.array(kind),
        "format_version": np.array(FORMAT_VERSION),
        "correction": np.array(
            [correction.min_neighbors, correction.fill_neighbors, correction.closing]
        ),
        "min_area": np.array(min_area),
        "meta_json": np.array(json.dumps(meta, sort_keys=True)),
    }
    if characterization is not None:
        out.update(characterization.to_arrays())
    return out


def open_model(path: str | os.PathLike, kind: str | None) -> dict[str, np.ndarray]:
    """Load an npz model file and check it is a ``kind`` model (any kind if None)."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"model file {str(p)!r} does not exist")
    try:
        with np.load(p, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"model file {str(p)!r} is not a readable .npz: {exc}") from None
    got = str(arrays.get("kind", "?"))
    if kind is not None and got != kind:
        raise ValueError(f"model file {str(p)!r} holds a {got!r} model, expected {kind!r}")
    if int(arrays.get("format_version", -1)) != FORMAT_VERSION:
        raise ValueError(f"model file {str(p)!r}: unsupported format version")
    return arrays


def common_fields(arrays: dict[str, np.ndarray]) -> dict:
    c = [int(v) for v in arrays["correction"]]
    return {
        "correction": Correction(*c),
        "min_area": int(arrays["min_area"]),
        "characterization": CharacterizationTable.from_arrays(arrays),
        "meta": json.loads(str(arrays["meta_json"])),
    }


def save_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with open(p, "wb") as fh:  # a file object keeps numpy from appending ".npz"
        np.savez_compressed(fh, **arrays)
