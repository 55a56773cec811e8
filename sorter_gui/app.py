"""Composition root: config → backends → cell services → main window (``sorter-gui``)."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    print("sorter-gui: the operator window is not built yet (issue 7).", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
