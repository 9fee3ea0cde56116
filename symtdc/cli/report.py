"""``--json [PATH]`` of the check commands (``model check``, ``tde check``, ``lmi check``,
``lmi lipschitz``): the report as JSON alone on stdout, or the text and the JSON in PATH."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from symtdc._outputs import check_output_path, write_atomic


def check_json(target: str | None) -> None:
    """Refuse a ``--json PATH`` that cannot be written, before any work."""
    if target not in (None, "-"):
        check_output_path("--json", target)


def emit(target: str | None, data: Mapping[str, Any], text: str) -> None:
    """Print the report: ``data`` as JSON for ``--json`` without a PATH (``target`` '-'),
    else ``text``, with ``data`` written to PATH and named when one is given."""
    if target == "-":
        print(json.dumps(data, indent=2))
        return
    print(text)
    if target:
        write_atomic(target, json.dumps(data, indent=2) + "\n")
        print(f"wrote {target}")


__all__ = ["check_json", "emit"]
