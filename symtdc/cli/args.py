"""argparse value types shared by the ``symtdc`` subcommands."""

from __future__ import annotations

import argparse


def floats(text: str) -> list[float]:
    """``1,2.5,3`` as a list of floats, or an argparse error naming the text."""
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
