"""The one walker of CasADi's instruction list (symtdc/instructions.py) under each rule
table, on the controllers' steps, against computations that do not use the walker:
CasADi's own evaluation, sampled points, CasADi's instruction count and sparsity, and the
error actually measured between a float32 and a float64 evaluation."""

from __future__ import annotations

import collections

import casadi as ca
import numpy as np
import pytest

from symtdc.codegen.errors import CodegenError
from symtdc.codegen.kernel import kernel_function, op_count
from symtdc.codegen.rounding import float_error_bound
from symtdc.controllers import CONTROLLER_NAMES, build_controller
from symtdc.errors import UnsupportedOperationError
from symtdc.instructions import NUMPY, OP_NAMES, program, stack
from symtdc.lmi.interval import IntervalFunction, IntervalUnsupportedError

N = 200  # points per controller


@pytest.fixture(scope="module", params=CONTROLLER_NAMES)
def controller(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    c = build_controller(request.param)
    p = np.asarray(c.p, dtype=float).ravel()
    return c, p


def _inputs(c, p: np.ndarray, rng: np.random.Generator, n: int = N) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    """Random (z, y, r) and gains within [1/2, 2] of the controller's own, one point per
    column (a gain of the other sign leaves the domain the steps are meant for)."""
    z, y, r = (rng.normal(size=(c.step.nnz_in(i), n)) for i in range(3))
    return [z, y, r, p[:, None] * rng.uniform(0.5, 2.0, (p.size, n))]


def test_numpy_table_equals_casadi(controller):  # type: ignore[no-untyped-def]
    c, p = controller
    X = _inputs(c, p, np.random.default_rng(1))
    got = program(c.step).evaluate(X)
    want = [np.asarray(a) for a in c.step.map(N)(*X)]
    for g, w in zip(got, want, strict=True):
        # the same operations in the same order: only numpy's and the C library's
        # elementary functions (|v|^gamma of velocity-free) may differ in the last bits
        scale = np.maximum(np.abs(w), 1.0)
        assert np.all(np.abs(g - w) <= 1e-12 * scale)


def test_interval_table_encloses_sampled_values(controller):  # type: ignore[no-untyped-def]
    c, p = controller
    rng = np.random.default_rng(2)
    try:
        IF = IntervalFunction(c.step)
    except IntervalUnsupportedError as exc:  # agsm, age, velocity-free: logical not
        assert "no interval rule for CasADi operation OP_NOT" in str(exc)
        return
    mid = _inputs(c, p, rng, 40)
    rad = [rng.uniform(0.0, 0.05, m.shape) * np.maximum(np.abs(m), 1.0) for m in mid]
    boxes = [(m - r, m + r) for m, r in zip(mid, rad, strict=True)]
    enclosures = IF(boxes)
    for _ in range(25):
        pts = [m + r * rng.uniform(-1.0, 1.0, m.shape) for m, r in zip(mid, rad, strict=True)]
        vals = [np.asarray(a) for a in c.step.map(40)(*pts)]
        for (lo, hi), v in zip(enclosures, vals, strict=True):
            assert np.all(lo <= v) and np.all(v <= hi)


def _graph_ops(fn: ca.Function) -> collections.Counter[str]:
    """Operations of ``fn`` counted on its expression graph (each distinct node once),
    not on its instruction list."""
    seen, count = set(), collections.Counter()
    todo = [o.nz[k] for o in fn.call(fn.sx_in()) for k in range(o.nnz())]
    while todo:
        e = todo.pop()
        if e.element_hash() in seen or e.is_symbolic() or e.is_constant():
            continue
        seen.add(e.element_hash())
        count[OP_NAMES[e.op()][3:].lower()] += 1
        todo += [e.dep(i) for i in range(e.n_dep())]
    return count


def test_operation_count_matches_casadi(controller):  # type: ignore[no-untyped-def]
    c, _ = controller
    step = c.step
    ins = step.sx_in()
    ops = op_count(step)
    assert ops.instructions == step.n_instructions() == sum(ops.by_op.values())
    # CasADi's node count is the instructions but the output writes
    assert step.n_nodes() == ops.instructions - ops.by_op["output"]
    assert ops.by_op["output"] == sum(step.nnz_out(i) for i in range(step.n_out()))
    # one read per input nonzero that the outputs depend on
    outs = ca.veccat(*step.call(ins))
    used = sum(ca.depends_on(outs, s[j]) for s in ins for j in range(s.numel()))
    assert ops.by_op["input"] == used
    arithmetic = {k: v for k, v in ops.by_op.items() if k not in ("input", "output", "const")}
    assert arithmetic == dict(_graph_ops(step))
    assert ops.arithmetic == sum(arithmetic.values())


def test_rounding_table_bounds_the_float32_error(controller):  # type: ignore[no-untyped-def]
    c, p = controller
    kernel = kernel_function(c.step, "k")
    rng = np.random.default_rng(3)
    X = _inputs(c, p, rng, 30)
    code = program(kernel)
    # the same program in float32: inputs and constants rounded, each operation in float32
    f32 = code.run(NUMPY, [x.astype(np.float32) for x in X], np.float32)
    f32 = [stack(o, 30) for o in f32]
    checked = 0
    for j in range(30):
        b = float_error_bound(kernel, [x[:, j] for x in X], "libm")
        if b.uncertain:
            continue
        checked += 1
        got = [o[:, j] for o in f32]
        for g, v, f, e, ex in zip(got, b.values, b.emulated, b.bounds, b.exact, strict=True):
            # IEEE-only entries exactly as emulated; the others within the factor 2 that
            # codegen/host.py allows for the second-order terms (numpy's float32 math
            # functions are held to the libm bound)
            assert np.all(np.where(ex, g == f, np.abs(g - v) <= 2 * e))
    assert checked >= 20


def test_unknown_operations_are_refused_by_name():
    x = ca.SX.sym("x")
    erfinv = ca.Function("f", [x], [ca.erfinv(x)])
    with pytest.raises(
        UnsupportedOperationError, match="f: no numpy rule for CasADi operation OP_ERFINV"
    ):
        program(erfinv).evaluate([np.zeros((1, 3))])
    with pytest.raises(
        IntervalUnsupportedError, match="no interval rule for CasADi operation OP_ERFINV"
    ):
        IntervalFunction(erfinv)
    with pytest.raises(CodegenError, match="no rounding rule for CasADi operation OP_ERFINV"):
        float_error_bound(erfinv, [np.zeros(1)])
    free = ca.Function("g", [x], [x * ca.SX.sym("p")], {"allow_free": True})
    with pytest.raises(UnsupportedOperationError, match="OP_PARAMETER"):
        program(free).evaluate([np.zeros((1, 3))])
    inner = ca.Function("sq", [x], [x**2], {"never_inline": True})
    call = ca.Function("h", [x], [inner(x) + 1])
    with pytest.raises(UnsupportedOperationError, match="OP_CALL"):
        program(call).evaluate([np.zeros((1, 3))])
    with pytest.raises(UnsupportedOperationError, match="SX"):
        program(ca.Function("m", [y := ca.MX.sym("y")], [y * 2]))
