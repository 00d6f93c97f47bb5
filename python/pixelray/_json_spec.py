"""Reading a JSON model (TF, depth function) given as a preset name or a file path."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

from .errors import PixelrayError


def read_spec(spec: str, presets: dict[str, Callable[[], Any]], what: str) -> tuple[Any, str]:
    """The parsed JSON of preset `spec` or of the file at path `spec`, and where it came from."""
    if spec in presets:
        return presets[spec](), f"preset {spec}"
    p = Path(spec)
    if not p.exists():
        raise PixelrayError(f"{p}: no such {what} file (or preset; presets are {', '.join(presets)}).")
    try:
        return json.loads(p.read_text()), str(p)
    except json.JSONDecodeError as e:
        raise PixelrayError(f"{p}: not valid JSON ({e.msg} at line {e.lineno}).") from e
