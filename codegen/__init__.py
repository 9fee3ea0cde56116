"""C export of any controller that obeys the contract, for the host and a Cortex-M4F.

``export_controller`` writes the C (CasADi's kernel, our C API, a README for firmware
authors, a Makefile fragment and a JSON manifest). ``HostController`` builds it with
gcc and calls it through ctypes; ``codegen.replay`` and ``codegen.pil`` run it on QEMU's
mps2-an386 board; ``codegen.benchmark`` measures it. See docs/codegen.md.
"""

from symtdc.codegen.errors import (
    BuildError,
    CodegenError,
    TargetRunError,
    ToolchainNotFoundError,
)
from symtdc.codegen.export import Export, export_controller
from symtdc.codegen.gate import GateReport, release_gate
from symtdc.codegen.options import ExportOptions

__all__ = [
    "BuildError",
    "CodegenError",
    "Export",
    "ExportOptions",
    "GateReport",
    "TargetRunError",
    "ToolchainNotFoundError",
    "export_controller",
    "release_gate",
]
