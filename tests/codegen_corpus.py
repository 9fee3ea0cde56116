"""Every generated C file, header, Makefile and README of symtdc, as a corpus of texts.

:func:`corpus` generates, with nothing compiled, the files of

* ``symtdc codegen``'s export (``<prefix>.h``, ``<prefix>.c``, the kernel's two files,
  ``<prefix>.mk``, ``README.md``, ``<prefix>.json``) for every controller of
  :data:`~symtdc.controllers.CONTROLLER_NAMES` in double and float (portable and libm
  math), with gains at run time and baked, and the variants of the README (an
  uncertified release) and of the prefix;
* the replay program's ``replay_config.h`` (the ``--verify`` replay on the Cortex-M4F)
  and the processor-in-the-loop program's ``pil_config.h`` with its plant and reference
  kernels (``--pil``), in float and double; the MCU and the host build compile these
  same files, so the target adds no text of its own;
* the realtime controller's sources (``symtdc.realtime``: codegen's files plus
  ``rt_config.h`` and ``binding.c``);
* the exports of a toy controller with what no controller of the table has (a matrix
  field, an empty layout, a nonzero initial memory).

``python tests/codegen_corpus.py``, run by the interpreter of the generator to record,
writes the SHA-256 of every text into ``tests/data/codegen_golden.json`` (with the commit
of that generator); ``tests/test_codegen_golden.py`` regenerates the corpus and compares.
The fixture is a regression oracle of the generator's output (made once by the generator
that wrote C from Python strings, before the templates, at the commit it names), not a
hard-coded result: a change of the generated text that is meant must regenerate it, and
say why.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import casadi as ca
import numpy as np

from symtdc.codegen.export import export_controller
from symtdc.codegen.options import ExportOptions
from symtdc.codegen.pil import pil_config, plant_and_reference
from symtdc.codegen.replay import record, replay_config
from symtdc.controllers import CONTROLLER_NAMES, build_controller
from symtdc.controllers.base import Controller
from symtdc.layout import Field, Layout
from symtdc.models import build_model
from symtdc.params import ArmParams
from symtdc.realtime.build import generate, plan
from symtdc.reference import Reference
from symtdc.simulation import IntegratorOptions, SimSettings, build_closed_loop

GOLDEN = Path(__file__).with_name("data") / "codegen_golden.json"

#: (label, options) of the exports of every controller
EXPORTS: tuple[tuple[str, ExportOptions], ...] = (
    ("double-runtime", ExportOptions()),
    ("double-baked", ExportOptions(bake_gains=True)),
    ("float-runtime", ExportOptions(real="float")),
    ("float-baked", ExportOptions(real="float", bake_gains=True)),
    ("float-libm", ExportOptions(real="float", math="libm")),
)


def _texts(folder: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted(folder.iterdir()) if p.is_file()}


class _Toy(Controller):
    """A controller whose memory starts away from zero (no controller of the table does)."""

    def z0(self) -> np.ndarray:
        return np.arange(1.0, self.z_layout.size + 1.0) / 3.0


def toy_controller() -> Controller:
    """What no controller of the table has, for the branches of the generator: a matrix
    field, a description holding a comment's end, an empty layout (r), a nonzero z0."""
    tdc = build_controller("tdc")
    z_layout = Layout(
        (Field("A", 2, 2, "a 2x2 block, */ in its text"), Field("s", 1, description="scalar"))
    )
    z, y, p = ca.SX.sym("z", 5), ca.SX.sym("y", tdc.y_layout.size), ca.SX.sym("p", tdc.p.size)
    r = ca.SX.sym("r", 0)
    tau = z[0:2] * p[0] + y[0:2] + ca.sin(z[4]) * p[1]
    step = ca.Function(
        "toy", [z, y, r, p], [tau, z * 0.5 + ca.vertcat(tau, tau, 0)], [*"zyrp"], ["tau", "z_next"]
    )
    return _Toy(
        "toy", 2, 1e-3, 1, step, z_layout, tdc.y_layout, Layout(()), tdc.p_layout, tdc.gains
    )


def toy_corpus(tmp: Path) -> Iterator[tuple[str, str]]:
    """(file label, text) of the exports of :func:`toy_controller`."""
    toy = toy_controller()
    for label, options in EXPORTS:
        ex = export_controller(toy, tmp / "toy" / label, options)
        for fname, text in _texts(ex.directory).items():
            yield f"toy/{label}/{fname}", text


def controller_corpus(name: str, tmp: Path) -> Iterator[tuple[str, str]]:
    """(file label, text) of every generated file of controller ``name``."""
    controller = build_controller(name)
    model = build_model("lagrange", controller.n)
    params = ArmParams.default(controller.n)
    reference = Reference.sine(controller.n)
    for label, options in EXPORTS:
        ex = export_controller(controller, tmp / name / label, options)
        for fname, text in _texts(ex.directory).items():
            yield f"{name}/{label}/{fname}", text
        if label.endswith("runtime"):
            rec = record(controller, model, params, samples=4, reference=reference)
            yield f"{name}/{label}/replay_config.h", replay_config(ex, rec)
            kernels = plant_and_reference(ex, model, params, reference, substeps=4)
            sim = SimSettings(time=0.01, h=controller.h, integrator=IntegratorOptions("rk", 4))
            s0 = build_closed_loop(controller, model, reference, sim).initial_state(params)
            config = pil_config(ex, kernels, s0, sim.samples, sim.divergence_limit)
            yield f"{name}/{label}/pil_config.h", config
            for k in kernels:
                yield f"{name}/{label}/{k.name}.h", k.header
                yield f"{name}/{label}/{k.name}.c", k.source
        if label in ("double-runtime", "float-runtime"):
            sources = generate(controller, options)
            for fname, text in sorted(plan(sources, "extension").files.items()):
                yield f"{name}/{label}/realtime/{fname}", text
    # the README of an uncertified release, and a prefix of one's own
    release = {"certified": False, "gate": {"failures": ["lemma 2: no certificate"]}}
    ex = export_controller(controller, tmp / name / "uncertified", ExportOptions(), release=release)
    yield f"{name}/uncertified/README.md", ex.files["readme"].read_text()
    yield f"{name}/uncertified/{ex.prefix}.json", ex.files["manifest"].read_text()
    ex = export_controller(controller, tmp / name / "prefix", ExportOptions(prefix="ctl"))
    for fname, text in _texts(ex.directory).items():
        yield f"{name}/prefix/{fname}", text


def digest(label: str, text: str) -> str:
    """SHA-256 of a text's UTF-8 bytes; of a manifest without its ``versions`` (of symtdc
    and CasADi: a release must not change the oracle, and CasADi's C is hashed itself)."""
    if label.endswith(".json"):
        manifest = json.loads(text)
        manifest.pop("versions")
        text = json.dumps(manifest, indent=2) + "\n"
    return hashlib.sha256(text.encode()).hexdigest()


def corpus(names: tuple[str, ...], tmp: Path) -> dict[str, str]:
    """File label -> SHA-256, for the controllers ``names``."""
    texts = [pair for n in names for pair in controller_corpus(n, tmp)]
    return {label: digest(label, text) for label, text in [*texts, *toy_corpus(tmp)]}


def main() -> None:
    """Write the fixture from the generator of the working tree."""
    import tempfile

    import symtdc

    # the commit of the generator that runs (the symtdc imported, not this file's)
    here = Path(symtdc.__file__).parent
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, check=True
    ).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        hashes = corpus(CONTROLLER_NAMES, Path(tmp))
    fixture = {
        "comment": (
            "SHA-256 of every file symtdc generates (tests/codegen_corpus.py), produced by "
            f"the pre-template generator (C text in Python strings) at commit {commit}. A "
            "regression oracle of the generated text, not a hard-coded result: "
            "tests/test_codegen_golden.py regenerates the corpus and compares every hash."
        ),
        "commit": commit,
        "files": hashes,
    }
    GOLDEN.write_text(json.dumps(fixture, indent=1, sort_keys=True) + "\n")
    print(f"{len(hashes)} files -> {GOLDEN}", file=sys.stderr)


if __name__ == "__main__":
    main()
