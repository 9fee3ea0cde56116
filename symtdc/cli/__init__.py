"""The ``symtdc`` command line: the only code that imports every part of the toolkit.

``main`` (simulate, paper, model check), ``batch`` (sweep, bench), ``lmi`` and
``codegen`` each add their subcommands; ``args`` holds the shared argument types.
"""
