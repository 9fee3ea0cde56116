"""Generated text (C sources, headers, Makefiles, READMEs) from template files.

Every file the toolkit generates is written from a Jinja2 template that lives beside the
code as package data, in the ``templates/`` folder of the package that generates it
(``symtdc.codegen``, ``symtdc.simulation``, ``symtdc.realtime``, ...): C stays C, readable
and greppable, and no Python source holds C text. One environment per package:

- ``StrictUndefined``: a name missing from the context is an error, never an empty string;
- ``keep_trailing_newline``: a template's final newline is kept, so output is byte-exact;
- ``trim_blocks`` and ``lstrip_blocks``: a line holding only a ``{% ... %}`` tag leaves
  nothing in the output, so loops and conditions can sit on their own lines;
- no autoescaping (this is C, not HTML).
"""

from __future__ import annotations

import functools
from importlib import resources
from typing import Any

FOLDER = "templates"


@functools.cache  # keyed by the package name (a value)
def environment(package: str) -> Any:
    """The Jinja2 environment of ``package``'s ``templates/`` folder."""
    import jinja2

    root = resources.files(package) / FOLDER
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(root)),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )


def render(package: str, name: str, **context: Any) -> str:
    """Render template ``name`` of ``package`` (e.g. ``"symtdc.codegen"``, ``"capi.h.j2"``)."""
    return str(environment(package).get_template(name).render(**context))


__all__ = ["FOLDER", "environment", "render"]
