"""The generated C, headers, Makefiles and READMEs are byte for byte those of the
generator before the templates (issue 22, point 4), and no library Python holds C.

``tests/data/codegen_golden.json`` holds the SHA-256 of every file of the corpus
(:mod:`codegen_corpus`: every controller, double and float, gains baked and at run time,
replay and PIL configuration, the realtime controller's sources), written once by the
generator that built C in Python strings. The whole corpus is generated again here
(nothing is compiled: about 4 s).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import casadi as ca
import pytest
from codegen_corpus import GOLDEN, corpus, toy_corpus

from symtdc.codegen.errors import CodegenError
from symtdc.codegen.kernel import generate_kernel
from symtdc.controllers import CONTROLLER_NAMES

ROOT = Path(__file__).resolve().parent.parent
#: C preprocessor text that must live in templates, not in Python source
C_TEXT = re.compile(r"#include|#define")
#: folders whose every .py is checked
CHECKED_FOLDERS = ("symtdc", "lmi", "codegen")


@pytest.fixture(scope="module")
def golden() -> dict[str, str]:
    return json.loads(GOLDEN.read_text())["files"]


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    return corpus(CONTROLLER_NAMES, tmp_path_factory.mktemp("corpus"))


def test_corpus_covers_every_controller_and_kind_of_file(golden):
    for name in CONTROLLER_NAMES:
        names = {label.rsplit("/", 1)[-1] for label in golden if label.startswith(f"{name}/")}
        for kind in ("README.md", "replay_config.h", "pil_config.h", "rt_config.h", "binding.c"):
            assert kind in names, (name, kind)
        assert {n.rsplit(".", 1)[-1] for n in names} >= {"h", "c", "mk", "md", "json"}


def test_the_toy_export_reaches_the_branches_the_table_does_not(tmp_path):
    texts = dict(toy_corpus(tmp_path))
    header, source = texts["toy/double-runtime/toy.h"], texts["toy/double-runtime/toy.c"]
    assert "toy_real A[2][2];" in header and "column k is A[k]" in header
    assert "* / in its text" in header  # a comment's end in a description is broken up
    assert "toy_real unused_;" in header and "toy_real flat[1]; toy_ref_fields" in header
    assert "static const toy_real toy_z0[5]" in source and "= toy_z0[i];" in source
    assert "toy_ref_is_packed" not in source  # an empty struct is not size-checked
    assert "(empty)" in texts["toy/double-runtime/README.md"]


def test_generated_files_are_byte_identical_to_the_pre_template_generator(golden, regenerated):
    assert sorted(regenerated) == sorted(golden)
    changed = sorted(label for label in golden if regenerated[label] != golden[label])
    assert not changed, f"{len(changed)} generated files changed: {changed[:10]}"


def python_sources() -> list[str]:
    """Every .py under the checked folders, relative to the repository."""
    return sorted(
        str(p.relative_to(ROOT)) for d in CHECKED_FOLDERS for p in (ROOT / d).rglob("*.py")
    )


@pytest.mark.parametrize("path", python_sources())
def test_no_python_source_holds_c_preprocessor_text(path):
    text = (ROOT / path).read_text()
    found = [m.group(0) for m in C_TEXT.finditer(text)]
    assert not found, f"{path} holds C text {found[:3]}: move it into a template"


def test_kernel_sizes_and_portable_math_are_read_from_casadis_c():
    x = ca.SX.sym("x", 3)
    fn = ca.Function("k_sin", [x], [ca.sin(x) * x[0], ca.exp(x[1])], ["x"], ["a", "b"])
    k = generate_kernel(fn, "float")
    declared = dict(re.findall(r"#define k_sin_SZ_(\w+) (\d+)", k.header))
    assert {key: str(v) for key, v in vars(k.sizes).items()} == {
        "arg": declared["ARG"],
        "res": declared["RES"],
        "iw": declared["IW"],
        "w": declared["W"],
    }
    assert (k.sizes.arg, k.sizes.res) == (fn.sz_arg(), fn.sz_res())
    lines = k.source.splitlines()
    at = lines.index("#include <math.h>")
    assert lines[at + 1 : at + 4] == ["#include <stdint.h>", "#include <string.h>", ""]
    assert lines[at + 4].startswith("/* symtdc portable float math")
    assert k.portable == {"sin", "exp"}
    assert k.source.count("static float symtdc_sinf(") == 1


def test_a_header_without_the_work_sizes_is_refused():
    from symtdc.codegen.kernel import _declared_sizes

    header = "#define k_SZ_ARG 1\n#define k_SZ_RES 2\n#define k_SZ_IW 0\n"
    with pytest.raises(CodegenError, match="does not declare k_SZ_W"):
        _declared_sizes(header, "k")
    assert _declared_sizes(header + "#  define k_SZ_W 7\n", "k").w == 7
