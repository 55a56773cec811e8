"""JSON that remembers where each object began, so that a problem can name its line.

``load_json(path)`` returns the document with every JSON object as a :class:`LineDict` (a
``dict`` with a ``line`` attribute, 1-based). Malformed JSON raises :class:`LabelError` naming
the file, line and column. The pure-Python scanner is slower than the C one; label files are
small enough.
"""

from __future__ import annotations

import bisect
import json
import json.decoder
import json.scanner
from pathlib import Path
from typing import Any

from sorter_gui.fileio import read_text
from sorter_gui.vision.formats.labels import LabelError


class LineDict(dict):  # type: ignore[type-arg]
    line: int = 0


def line_of(obj: Any, default: int | None = None) -> int | None:
    return obj.line if isinstance(obj, LineDict) else default


def _decoder(text: str) -> json.JSONDecoder:
    newlines = [i for i, ch in enumerate(text) if ch == "\n"]
    decoder = json.JSONDecoder()

    def parse_object(s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo=None):  # type: ignore[no-untyped-def]
        end = s_and_end[1]
        pairs, new_end = json.decoder.JSONObject(
            s_and_end, strict, scan_once, None, lambda items: items, memo
        )
        obj = LineDict(pairs)
        obj.line = bisect.bisect_left(newlines, end - 1) + 1
        return obj, new_end

    decoder.parse_object = parse_object  # type: ignore[attr-defined]
    decoder.scan_once = json.scanner.py_make_scanner(decoder)  # type: ignore[attr-defined]
    return decoder


def loads(text: str, source: str) -> Any:
    try:
        return _decoder(text).decode(text)
    except json.JSONDecodeError as exc:
        raise LabelError(
            f"{source}:{exc.lineno}: not valid JSON (column {exc.colno}: {exc.msg})"
        ) from None


def load_json(path: Path) -> Any:
    return loads(read_text(path, "label file", LabelError, encoding="utf-8-sig"), str(path))
