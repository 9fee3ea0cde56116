"""One walker of a CasADi SX Function's instruction list, with rule tables.

Instruction k of an SX Function is an ``OP_*`` code (``instruction_id``), operands
(``instruction_input``) and results (``instruction_output``). ``OP_INPUT`` reads nonzero j
of input i (operands (i, j)), ``OP_OUTPUT`` writes nonzero j of output i (results (i, j)),
``OP_CONST`` loads ``instruction_constant``; every other code computes a work entry from
one or two. :func:`program` reads the list once; :meth:`Program.run` replays it under a
**rule table**, a dict from ``OP_*`` code to a function of the operands' values: numpy
(:data:`NUMPY`), intervals (``lmi/interval.py``), rounding bounds (``codegen/rounding.py``).
The operation count (``codegen/kernel.py``) reads :attr:`Program.code`. An operation a
table has no rule for (a free variable's ``OP_PARAMETER``, an ``OP_CALL``) is refused by
:meth:`Program.require`, by name.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import casadi as ca
import numpy as np

from symtdc.errors import UnsupportedOperationError
from symtdc.memo import Memo

V = TypeVar("V")
Rules = Mapping[int, Callable[..., Any]]

#: the name of every CasADi operation code, ``OP_`` included
OP_NAMES: dict[int, str] = {getattr(ca, a): a for a in dir(ca) if a.startswith("OP_")}
#: the codes that move data rather than compute: the walker's own
DATA_OPS = frozenset((ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST))


@dataclass(frozen=True)
class Program:
    """An SX Function's instruction list, read once.

    Attributes
    ----------
    name
        The Function's name, for messages.
    code
        Per instruction: (``OP_*`` code, operands, results, constant or 0.0).
    nnz_out
        Nonzeros of each output.
    ops
        The operation codes used, each once, in the order of first use.
    """

    name: str
    code: tuple[tuple[int, tuple[int, ...], tuple[int, ...], float], ...]
    nnz_out: tuple[int, ...]
    ops: tuple[int, ...]

    def require(self, rules: Rules, what: str, error: type[Exception]) -> None:
        """Raise ``error`` naming the first operation ``rules`` has no rule for."""
        for op in self.ops:
            if op not in rules and op not in DATA_OPS:
                name = OP_NAMES.get(op, str(op))
                raise error(f"{self.name}: no {what} rule for CasADi operation {name}")

    def run(
        self,
        rules: Rules,
        inputs: Sequence[Sequence[V]],
        constant: Callable[[float], V],
        trace: Callable[[int, V], None] | None = None,
    ) -> list[list[V]]:
        """Replay the instructions: the value of every output nonzero, per output.

        Parameters
        ----------
        rules
            The value of an operation from its operands' values, by ``OP_*`` code
            (checked with :meth:`require` first).
        inputs
            ``inputs[i][j]``: the value of nonzero j of input i.
        constant
            The value of a constant.
        trace
            Called with (instruction index, value) after every operation, if given.
        """
        work: dict[int, V] = {}
        zero = constant(0.0)
        outs = [[zero] * m for m in self.nnz_out]
        for k, (op, args, res, c) in enumerate(self.code):
            if op == ca.OP_OUTPUT:
                outs[res[0]][res[1]] = work[args[0]]
            elif op == ca.OP_INPUT:
                work[res[0]] = inputs[args[0]][args[1]]
            elif op == ca.OP_CONST:
                work[res[0]] = constant(c)
            else:
                work[res[0]] = value = rules[op](*(work[a] for a in args))
                if trace is not None:
                    trace(k, value)
        return outs

    def evaluate(self, inputs: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Per output, its (nnz, N) values at N points, given per input as (nnz, N), by
        numpy (:data:`NUMPY`): CasADi's arithmetic on whole arrays (numpy's and the C
        library's elementary functions may differ in the last bit).

        Raises
        ------
        UnsupportedOperationError
            For an operation numpy does not mirror here.
        """
        self.require(NUMPY, "numpy", UnsupportedOperationError)
        width = np.shape(inputs[0])[1] if inputs else 1
        with np.errstate(all="ignore"):  # like CasADi: log(0) is -inf, not a warning
            outs = self.run(NUMPY, [np.asarray(x, dtype=float) for x in inputs], float)
        return [stack(o, width) for o in outs]


_PROGRAMS: Memo[Program] = Memo("instruction lists", 64)


def program(fn: ca.Function) -> Program:
    """``fn``'s instruction list (read once per Function, by its serialized form).

    Raises
    ------
    UnsupportedOperationError
        If ``fn`` is not an SX Function.
    """
    if not fn.is_a("SXFunction"):
        raise UnsupportedOperationError(f"{fn.name()}: the instruction walker needs an SX Function")
    key = hashlib.sha256(fn.serialize().encode()).hexdigest()
    return _PROGRAMS.get(key, lambda: _read(fn))


def _read(fn: ca.Function) -> Program:
    code = tuple(
        (
            op := fn.instruction_id(k),
            tuple(fn.instruction_input(k)),
            tuple(fn.instruction_output(k)),
            float(fn.instruction_constant(k)) if op == ca.OP_CONST else 0.0,
        )
        for k in range(fn.n_instructions())
    )
    nnz_out = tuple(fn.nnz_out(i) for i in range(fn.n_out()))
    return Program(fn.name(), code, nnz_out, tuple(dict.fromkeys(op for op, *_ in code)))


def _bool(f: Callable[..., np.ndarray]) -> Callable[..., np.ndarray]:
    """A comparison giving 1.0 or 0.0 in the operands' precision."""
    return lambda *a: f(*a).astype(np.result_type(*a))


#: numpy evaluation: CasADi's operations on arrays (sign(0) = 0, comparisons give 1.0/0.0)
NUMPY: dict[int, Callable[..., np.ndarray]] = {
    ca.OP_ASSIGN: lambda x: x, ca.OP_NEG: np.negative, ca.OP_EXP: np.exp, ca.OP_LOG: np.log,
    ca.OP_SQRT: np.sqrt, ca.OP_SQ: np.square, ca.OP_TWICE: lambda x: 2.0 * x,
    ca.OP_SIN: np.sin, ca.OP_COS: np.cos, ca.OP_TAN: np.tan, ca.OP_ASIN: np.arcsin,
    ca.OP_ACOS: np.arccos, ca.OP_ATAN: np.arctan, ca.OP_SINH: np.sinh, ca.OP_COSH: np.cosh,
    ca.OP_TANH: np.tanh, ca.OP_FABS: np.fabs, ca.OP_SIGN: np.sign, ca.OP_INV: np.reciprocal,
    ca.OP_FLOOR: np.floor, ca.OP_CEIL: np.ceil, ca.OP_NOT: _bool(lambda x: x == 0),
    ca.OP_ADD: np.add, ca.OP_SUB: np.subtract, ca.OP_MUL: np.multiply, ca.OP_DIV: np.divide,
    ca.OP_POW: np.power, ca.OP_CONSTPOW: np.power, ca.OP_FMIN: np.fmin, ca.OP_FMAX: np.fmax,
    ca.OP_ATAN2: np.arctan2, ca.OP_FMOD: np.fmod, ca.OP_COPYSIGN: np.copysign,
    ca.OP_LT: _bool(np.less), ca.OP_LE: _bool(np.less_equal), ca.OP_EQ: _bool(np.equal),
    ca.OP_NE: _bool(np.not_equal), ca.OP_IF_ELSE_ZERO: lambda c, x: np.where(c != 0, x, 0.0),
}  # fmt: skip


def stack(rows: Sequence[Any], width: int) -> np.ndarray:
    """(len(rows), width) array of rows that are arrays of ``width`` or scalars."""
    out = np.zeros((len(rows), width))
    for j, row in enumerate(rows):
        out[j] = row
    return out
