"""Reading a Zenoh json5 configuration file with one clear error (``--config`` of ``comets
node`` and ``comets router``, the files of deploy/zenoh/ and of the secure profile)."""

from __future__ import annotations

import json
from pathlib import Path

from deploy.errors import UsageError

MODES = ("peer", "client", "router")


class ConfigFileError(UsageError, ValueError):
    """A Zenoh configuration file that cannot be used (the message names the file)."""


def load_zenoh_config(path: str | Path):
    """The parsed :class:`zenoh.Config` of ``path``; :class:`ConfigFileError` naming the file
    and Zenoh's first line of complaint when it is unreadable, not json5, not a Zenoh
    configuration, or names no valid ``mode``."""
    import zenoh

    p = Path(path)
    try:
        p.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ConfigFileError(f"cannot read Zenoh configuration {p}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigFileError(f"{p}: not a Zenoh json5 configuration (not UTF-8 text)") from None
    try:
        conf = zenoh.Config.from_file(str(p))
        mode = json.loads(conf.get_json("mode"))
    except Exception as exc:  # noqa: BLE001 - zenoh raises its own ZError for any complaint
        lines = [ln.strip(" |=^-") for ln in str(exc).splitlines()]
        what = " ".join(ln for ln in lines if ln).split(" at /")[0] or type(exc).__name__
        raise ConfigFileError(f"{p}: not a usable Zenoh configuration ({what[:240]})") from None
    if mode is not None and mode not in MODES:
        raise ConfigFileError(f"{p}: mode must be one of {', '.join(MODES)}, got {mode!r}")
    return conf
