"""``python -m symtdc.cli``: the ``symtdc`` command."""

from symtdc.cli.main import main

raise SystemExit(main())
