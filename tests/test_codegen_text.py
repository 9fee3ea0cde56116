"""codegen without a compiler: C text rewrites, names, options, the C API's text, the
manifest, operation counts and the rounding analysis, each against an independent
computation."""

from __future__ import annotations

import json
import re

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from symtdc.codegen.ctext import (
    float_literal,
    is_float_literal,
    join,
    require_all_pointers,
    silence_unused_parameters,
    to_float,
    tokenize,
)
from symtdc.codegen.errors import CodegenError
from symtdc.codegen.export import check_contract, export_controller
from symtdc.codegen.kernel import generate_kernel, kernel_function, op_count
from symtdc.codegen.options import ExportOptions, c_identifier, field_identifiers
from symtdc.codegen.portable import portable_source
from symtdc.codegen.rounding import float_error_bound
from symtdc.controllers import CONTROLLER_NAMES, build_controller
from symtdc.controllers.base import Controller

SNIPPET = """/* a comment with 1.5 and sin( inside */
#include <math.h>
#define KEEP 2.5
static int f(const double** arg, double** res, int* iw, double* w, int mem) {
  double a0 = arg[0]? arg[0][3] : 0;
  if (iw) { a0 = sin(a0) * 0.5 + fmax(a0, 1e-3) - pow(a0, 2.); }
  if (res[1]!=0) res[1][0]=a0;
  return 0;
}
const char* s = "pow(1.5)";
"""


def test_tokenizer_round_trips_generated_c():
    c = build_controller("velocity-free")
    src = generate_kernel(kernel_function(c.step, "k"), "double").source
    assert join(tokenize(src)) == src
    assert join(tokenize(SNIPPET)) == SNIPPET


def test_silence_unused_parameters_only_adds_casts_for_unused():
    out = silence_unused_parameters(SNIPPET)
    assert "(void)w; (void)mem;" in out
    assert "(void)iw" not in out and "(void)arg" not in out  # they are used
    assert out.replace(" (void)w; (void)mem;", "") == SNIPPET


def test_require_all_pointers_drops_each_null_check():
    out, n = require_all_pointers(SNIPPET)
    assert n == 2
    assert "double a0 = arg[0][3];" in out and "res[1][0]=a0;" in out
    assert "?" not in out.split("static int")[1].split("return")[0]


def test_float_rewrite_touches_code_only():
    f = to_float(SNIPPET.replace("double", "casadi_real"), "libm")
    code = f.source
    assert "sinf(a0) * 5.e-01f" in code and "fmaxf(a0, 1.e-03f)" in code
    assert "powf(a0, 2.e+00f)" in code
    assert "/* a comment with 1.5 and sin( inside */" in code  # comment untouched
    assert "#define KEEP 2.5" in code  # preprocessor untouched
    assert '"pow(1.5)"' in code  # string untouched
    assert f.functions == {"sin", "fmax", "pow"}
    assert not f.portable


def test_portable_rewrite_calls_our_functions_and_refuses_what_it_lacks():
    f = to_float("x = pow(a, b) + sin(c) + fabs(d);", "portable")
    assert f.source == "x = symtdc_powf(a, b) + symtdc_sinf(c) + fabsf(d);"
    assert f.portable == {"pow", "sin"}
    with pytest.raises(CodegenError, match="tanh"):
        to_float("x = tanh(a);", "portable")
    with pytest.raises(CodegenError, match="double"):
        to_float("double x = 1;", "libm")


def test_portable_source_brings_its_dependencies_once():
    src = portable_source({"pow", "cos"})
    for fn in ("symtdc_scale2f", "symtdc_expf", "symtdc_logf", "symtdc_powf", "symtdc_cosf"):
        assert src.count(f"static float {fn}(") == 1
    assert "symtdc_sinf(" not in src
    with pytest.raises(CodegenError):
        portable_source({"erf"})


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False, min_value=-3e38, max_value=3e38))
def test_float_literal_reads_back_as_the_nearest_float(x):
    text = repr(x)
    if not is_float_literal(text):
        text += ".0"
    spelled = float_literal(text)
    assert spelled.endswith("f") and is_float_literal(spelled[:-1])
    assert np.float32(float(spelled[:-1])) == np.float32(x)  # the C compiler's reading


def test_float_literal_beyond_float_range_is_an_error():
    with pytest.raises(CodegenError, match="float range"):
        float_literal("1e39")


def test_c_identifiers():
    assert c_identifier("velocity-free") == "velocity_free"
    assert c_identifier("2link") == "_2link"
    for bad in ("int", "---", ""):
        with pytest.raises(CodegenError):
            c_identifier(bad)
    with pytest.raises(CodegenError, match="collide"):
        field_identifiers(("k-1", "k_1"), "p")


def test_options_are_validated():
    with pytest.raises(CodegenError):
        ExportOptions(real="half")  # type: ignore[arg-type]
    with pytest.raises(CodegenError):
        ExportOptions(math="fast")  # type: ignore[arg-type]
    with pytest.raises(CodegenError):
        ExportOptions(prefix="my-ctrl")
    assert ExportOptions(real="float", bake_gains=True).tag() == "float-baked"


def _parse_union(header: str, name: str) -> dict[str, int]:
    """Member -> number of entries, read back from the generated header."""
    before, found, _ = header.partition(f"}} {name}_fields;")
    assert found, name
    body = before.rsplit("typedef struct {", 1)[1]
    out = {}
    for line in body.splitlines():
        m = re.match(r"\s+\w+ (\w+)((?:\[\d+\])*);", line)
        if m:
            dims = [int(d) for d in re.findall(r"\[(\d+)\]", m.group(2))]
            out[m.group(1)] = int(np.prod(dims)) if dims else 1
    return out


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_header_structs_follow_the_layouts(name, tmp_path):
    c = build_controller(name)
    ex = export_controller(c, tmp_path, ExportOptions())
    header = ex.files["header"].read_text()
    P = ex.prefix
    for suffix, lay in (
        ("z", c.z_layout),
        ("params", c.p_layout),
        ("meas", c.y_layout),
        ("ref", c.r_layout),
    ):
        members = _parse_union(header, f"{P}_{suffix}")
        assert members == {f.name.replace("-", "_"): f.size for f in lay.fields}
        macro = {"z": "Z", "params": "P", "meas": "Y", "ref": "R"}[suffix]
        assert f"#define {P.upper()}_N{macro} {lay.size}\n" in header
    manifest = json.loads(ex.files["manifest"].read_text())
    assert [f["name"] for f in manifest["layouts"]["z"]] == list(c.z_layout.names)
    assert manifest["p"] == pytest.approx(c.p.tolist())
    assert manifest["kernel"] == f"{P}_kernel"
    text = ex.files["readme"].read_text()
    assert f"{P}_step(&state, &params, &meas, &ref, &out)" in text
    assert f"include path/to/{P}.mk" in ex.files["makefile"].read_text()


def test_baked_kernel_has_no_p_input_and_folds_the_gains(tmp_path):
    c = build_controller("tdc")
    runtime = export_controller(c, tmp_path / "r", ExportOptions()).kernel.function
    baked = export_controller(c, tmp_path / "b", ExportOptions(bake_gains=True)).kernel.function
    assert runtime.name_in() == ["z", "y", "r", "p"] and baked.name_in() == ["z", "y", "r"]
    rng = np.random.default_rng(3)
    z, y, r = rng.normal(size=2), rng.normal(size=6), rng.normal(size=6)
    for a, b in zip(baked(z, y, r), c.step(z, y, r, c.p), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-15)


def test_operation_count_by_hand():
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.vertcat(ca.sin(x[0]) * x[1] + 2.0, x[0] - x[1])])
    ops = op_count(f)
    assert ops.by_op["sin"] == 1 and ops.by_op["mul"] == 1
    assert ops.by_op["add"] == 1 and ops.by_op["sub"] == 1
    assert ops.arithmetic == 4
    assert ops.instructions == f.n_instructions()


def test_contract_is_checked_before_work():
    c = build_controller("tdc")
    z, y, r, p = (ca.SX.sym(k, c.step.numel_in(i)) for i, k in enumerate("zyrp"))
    bad_step = ca.Function("bad", [z, y, r, p], [z, z], ["z", "y", "r", "p"], ["u", "z_next"])
    bad = Controller(
        c.name,
        c.n,
        c.h,
        c.delay_steps,
        bad_step,
        c.z_layout,
        c.y_layout,
        c.r_layout,
        c.p_layout,
        c.gains,
    )
    with pytest.raises(CodegenError, match="tau"):
        check_contract(bad)


def test_rounding_analysis_of_a_small_function_by_hand():
    x = ca.SX.sym("x")
    y = ca.SX.sym("y")
    f = ca.Function("f", [x, y], [x * 0.1 + y, ca.sign(x - y)])
    b = float_error_bound(f, [np.array([1.0]), np.array([2.0])])
    u = 2.0**-24
    c = float(np.float32(0.1))
    prod = float(np.float32(c))  # fl(1 * fl(0.1)) is exact
    exact = float(np.float32(prod + 2.0))
    assert b.exact[0][0] and b.emulated[0][0] == exact  # IEEE: known exactly
    assert b.bounds[0][0] == abs(exact - 2.1)
    assert b.bounds[0][0] <= 2 * u * 2.1 + 1e-12
    assert b.values[1][0] == -1.0 and b.uncertain is None
    near = float_error_bound(f, [np.array([1.0]), np.array([1.0 + 1e-12])])
    assert near.uncertain is not None and "branch" in near.uncertain  # x rounds onto y
