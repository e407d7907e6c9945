"""Reading YAML / JSON input files safely: one reader for problem files, delay files and
sweep specs, with the same one-line errors everywhere.

YAML is read with ``yaml.safe_load`` only: loading never executes anything.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import InputValueError

__all__ = ["MAX_INPUT_BYTES", "read_mapping", "reject_unknown"]

#: larger input files are refused before they are read
MAX_INPUT_BYTES = 16 * 1024 * 1024


def read_mapping(path, *, what: str = "input file", hint: str = "") -> dict:
    """The top-level mapping of a YAML (any suffix but ``.json``) or JSON file.

    Parameters
    ----------
    path : str or Path
    what : str
        How the file is named in error messages ("problem file", "sweep spec", ...).
    hint : str
        Appended to the "must be a mapping" error (e.g. "with keys A0, Ad, ...").

    Raises
    ------
    InputValueError
        Unreadable, too large, not UTF-8, not valid YAML/JSON, or not a mapping.
    """
    import yaml

    path = Path(path)
    try:
        if path.stat().st_size > MAX_INPUT_BYTES:
            raise InputValueError(f"{what} {path} is too large (> {MAX_INPUT_BYTES} bytes)")
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputValueError(f"cannot read {what} {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise InputValueError(f"{what} {path}: not UTF-8 text") from None
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        msg = str(exc).strip()
        first = msg.splitlines()[0] if msg else type(exc).__name__
        raise InputValueError(f"{what} {path}: not valid YAML/JSON ({first})") from None
    if not isinstance(data, dict):
        raise InputValueError(f"{what} {path}: the top level must be a mapping"
                              + (f" {hint}" if hint else ""))
    return data


def reject_unknown(d, allowed, where: str, source: str) -> dict:
    """``d`` itself if it is a mapping with only ``allowed`` keys (``{}`` for ``None``), else
    a one-line :class:`InputValueError` naming the unknown keys and the known ones."""
    if d is None:
        return {}
    if not isinstance(d, dict):
        raise InputValueError(f"{source}: {where} must be a mapping")
    bad = sorted(str(k) for k in set(d) - set(allowed))
    if bad:
        raise InputValueError(f"{source}: {where}: unknown key(s) {bad}; known: "
                              f"{sorted(allowed)}")
    return d
