"""``RealtimeController``: a controller's codegen C, loaded into Python, its state in C.

One object is one controller of the table built as ``symtdc codegen`` builds it: the
same experiment options, the same export options, the same C. ``step(y, r)`` calls the
C step once; the memory z never leaves C unless :attr:`~RealtimeController.state` is
read. :class:`RealtimeBatch` holds K independent controllers and steps them in one call.
See docs/realtime.md.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from symtdc.codegen.capi import ERROR_CODES
from symtdc.codegen.host import bind
from symtdc.codegen.options import ExportOptions, Math, Real, default_measurement
from symtdc.controllers.base import Controller
from symtdc.errors import DimensionError, ParameterError
from symtdc.layout import Layout
from symtdc.realtime import build

#: return code -> name (``ERR_NONFINITE_INPUT`` ...)
CODE_NAMES: dict[int, str] = {code: name for name, (code, _) in ERROR_CODES.items()}


class RealtimeInputError(DimensionError):
    """An array given to a realtime controller has the wrong shape."""


class RealtimeStepError(FloatingPointError):
    """The C step refused a sample: a non-finite input or output (nothing was written).

    Attributes
    ----------
    code
        The C API's return code (:data:`symtdc.codegen.capi.ERROR_CODES`).
    row
        Index of the controller in a batch (the first that failed), or -1.
    """

    def __init__(self, code: int, row: int = -1) -> None:
        self.code, self.row = int(code), int(row)
        name = CODE_NAMES.get(self.code, "unknown")
        doc = dict(ERROR_CODES.values()).get(self.code, "")
        where = f"controller {self.row} of the batch: " if self.row >= 0 else ""
        super().__init__(f"{where}step returned {self.code} ({name}: {doc})")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.code, self.row))


class _CtypesCore:
    """The C API called through ctypes: the interface of binding.c's ``Core``, in Python.

    Inputs are copied into preallocated numpy buffers whose addresses were taken once.
    """

    def __init__(self, lib: Any, sources: build.Sources, K: int, nan_on_error: bool) -> None:
        import ctypes

        spec = sources.spec
        lay = spec.layouts
        self.K, self._nan = K, nan_on_error
        self._dtype = np.float32 if sources.options.is_float else np.float64
        self._n = {k: lay[k].size for k in ("z", "p", "y", "r", "tau")}
        # a P_state is z, then z_next; C has no empty arrays
        self._st, self._prm, self._y, self._r = (
            np.zeros((K, (2 if k == "z" else 1) * max(self._n[k], 1)), self._dtype) for k in "zpyr"
        )
        self._tau = np.zeros((K, self._n["tau"]), self._dtype)
        self._codes = np.zeros(K, np.int32)
        self._init, self._default, self._step = bind(lib, spec.prefix, ctypes.c_void_p)

        def rows(a: np.ndarray) -> list[int]:
            return [a.ctypes.data + k * a.strides[0] for k in range(K)]

        self._ptrs = list(
            zip(rows(self._st), rows(self._prm), rows(self._y), rows(self._r), rows(self._tau),
                strict=True)
        )  # fmt: skip
        self._ny, self._nr = self._n["y"], self._n["r"]
        for st, prm, *_ in self._ptrs:
            self._init(st)
            self._default(prm)

    def _take(self, a: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
        arr = np.asarray(a, dtype=self._dtype)
        if arr.shape != shape:
            raise RealtimeInputError(f"{what}: expected shape {shape}, got {arr.shape}")
        return arr

    def _out(self, out: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray:
        if out is None:
            return np.empty(shape, self._dtype)
        if (
            not isinstance(out, np.ndarray)
            or out.dtype != self._dtype
            or out.shape != shape
            or not out.flags.c_contiguous
            or not out.flags.writeable
        ):
            raise RealtimeInputError(
                f"out: expected a writable C-contiguous {np.dtype(self._dtype).name} array of "
                f"shape {shape}"
            )
        return out

    def step(self, y: Any, r: Any, out: np.ndarray | None = None) -> np.ndarray:
        if self.K != 1:
            raise TypeError("step: this holds a batch; use step_batch(Y, R)")
        self._y[0, : self._ny] = self._take(y, (self._ny,), "y")
        self._r[0, : self._nr] = self._take(r, (self._nr,), "r")
        code = self._step(*self._ptrs[0])
        self._codes[0] = code
        if code:
            raise RealtimeStepError(code)
        res = self._out(out, (self._n["tau"],))
        res[:] = self._tau[0]
        return res

    def step_batch(self, Y: Any, R: Any, out: np.ndarray | None = None) -> np.ndarray:
        self._y[:, : self._ny] = self._take(Y, (self.K, self._ny), "Y")
        self._r[:, : self._nr] = self._take(R, (self.K, self._nr), "R")
        res = self._out(out, (self.K, self._n["tau"]))
        for k, ptrs in enumerate(self._ptrs):
            code = self._step(*ptrs)
            self._codes[k] = code
            if code:
                self._tau[k] = np.nan
        res[:] = self._tau
        bad = np.flatnonzero(self._codes)
        if bad.size and not self._nan:
            raise RealtimeStepError(int(self._codes[bad[0]]), int(bad[0]))
        return res

    def reset(self) -> None:
        for st, *_ in self._ptrs:
            self._init(st)
        self._codes[:] = 0

    def get_state(self) -> np.ndarray:
        return self._st[:, : self._n["z"]].copy()

    def set_state(self, z: Any) -> None:
        self._st[:, : self._n["z"]] = self._take(z, (self.K, self._n["z"]), "state")

    def get_params(self) -> np.ndarray:
        return self._prm[:, : self._n["p"]].copy()

    def set_params(self, p: Any) -> None:
        self._prm[:, : self._n["p"]] = self._take(p, (self.K, self._n["p"]), "p")

    def get_codes(self) -> np.ndarray:
        return self._codes.copy()


def _layout(key: str, doc: str) -> property:
    """The property of one of the C's layouts (``y``, ``r``, ``z``, ``p``)."""

    def get(self: _Base) -> Layout:
        return self.sources.spec.layouts[key]

    return property(get, doc=doc)


class _Base:
    """What a single controller and a batch share: the C, the layouts, the gains, the
    state. A single controller's arrays are 1-D (row 0 of the core's), a batch's (K, n)."""

    _single = False

    def __init__(
        self,
        controller: Controller,
        options: ExportOptions | None = None,
        K: int = 1,
        *,
        nan_on_error: bool = False,
        backend: str = "auto",
        cache: str | Path | None = None,
        _sources: build.Sources | None = None,
    ) -> None:
        if not isinstance(K, int | np.integer) or K < 1:
            raise ParameterError(f"K: expected a positive integer, got {K!r}")
        options = options or ExportOptions()
        chosen = build.choose_backend(backend)
        self.controller = controller
        self.options = options
        self.sources = _sources or build.generate(controller, options)
        self.loaded = build.load(self.sources, chosen, cache)
        self._K = int(K)
        lib = self.loaded.library
        if self.loaded.plan.backend == "extension":
            lib.set_errors(RealtimeInputError, RealtimeStepError)
            self._core = lib.Core(self._K, nan_on_error)
        else:
            self._core = _CtypesCore(lib, self.sources, self._K, nan_on_error)
        self.dtype = np.dtype(np.float32 if options.is_float else np.float64)
        # the C method itself: no Python frame per call
        self.step = self._core.step if self._single else self._core.step_batch

    @property
    def backend(self) -> str:
        """``"extension"`` or ``"ctypes"`` (:mod:`symtdc.realtime.build`)."""
        return self.loaded.plan.backend

    y_layout = _layout("y", "What ``y`` holds by name (``q``, ``dq``, ``ddq_prev``) as C reads it.")
    r_layout = _layout("r", "What ``r`` holds: q_d, q̇_d, q̈_d.")
    z_layout = _layout("z", "What the state holds.")
    p_layout = _layout("p", "What the gain vector holds.")

    @property
    def n(self) -> int:
        """Number of joints (entries of tau)."""
        return self.sources.spec.n

    @property
    def h(self) -> float:
        """Sample time (s) the controller was built for."""
        return self.sources.spec.h

    @property
    def z0(self) -> np.ndarray:
        """The initial state that :meth:`reset` restores."""
        return np.asarray(self.sources.spec.z0, dtype=self.dtype)

    def reset(self) -> None:
        """Set every state to the controller's initial state z0."""
        self._core.reset()

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}({self.controller.name!r}, n={self.n}, "
            f"{self.options.tag()}, {self.backend}" + (")" if self._single else f", K={self._K})")
        )

    @property
    def state(self) -> np.ndarray:
        """A copy of the memory z (by :attr:`z_layout`); of a batch, the K states, (K, nz)."""
        Z = self._core.get_state()
        return Z[0] if self._single else Z

    @state.setter
    def state(self, z: Any) -> None:
        self._core.set_state(self._rows("state", z, self.z_layout.size))

    @property
    def p(self) -> np.ndarray:
        """A copy of the gain vector the step uses (by :attr:`p_layout`); of a batch, the K
        gain vectors, (K, np) (assigning one vector sets every row)."""
        P = self._core.get_params()
        return P[0] if self._single else P

    @p.setter
    def p(self, p: Any) -> None:
        if self.options.bake_gains:
            raise ParameterError("p: the gains are baked into this build (bake_gains=True)")
        p = np.asarray(p, dtype=self.dtype)
        if not self._single and p.ndim == 1:
            p = np.broadcast_to(p, (self._K, p.size)).copy()
        self._core.set_params(self._rows("p", p, self.p_layout.size))

    def _rows(self, what: str, value: Any, size: int) -> np.ndarray:
        """``value`` as the rows the core takes (it checks a batch's shape itself)."""
        a = np.asarray(value, dtype=self.dtype)
        if not self._single:
            return a
        if a.shape != (size,):
            raise RealtimeInputError(f"{what}: expected shape ({size},), got {a.shape}")
        return a.reshape(1, -1)


#: keywords of from_experiment / from_gains that are export options, not experiment ones
EXPORT_KEYS: tuple[str, ...] = ("real", "bake_gains", "math", "prefix")


class RealtimeController(_Base):
    """A controller of the table compiled to C (``symtdc codegen``'s C) and called from
    Python; its state lives in C.

    Build one with :meth:`from_experiment` or :meth:`from_gains`, or from a built
    :class:`~symtdc.controllers.base.Controller` directly.

    Parameters
    ----------
    controller
        Any controller obeying the contract.
    options
        Export options (``real``, ``bake_gains``, ``math``, ``prefix``), as ``codegen``.
    backend
        ``"auto"`` (the CPython extension when Python's headers are installed, else
        ctypes), ``"extension"`` or ``"ctypes"``.
    cache
        Folder of compiled libraries (default: symtdc's cache,
        :func:`symtdc.simulation.compiled.default_cache_dir`).

    Examples
    --------
    >>> from symtdc.experiment import Experiment
    >>> ctrl = RealtimeController.from_experiment(Experiment(controller="tdc"))
    >>> ctrl.reset()
    >>> tau = ctrl.step(np.zeros(ctrl.y_layout.size), np.zeros(ctrl.r_layout.size))
    """

    _single = True

    def __init__(
        self,
        controller: Controller,
        options: ExportOptions | None = None,
        *,
        backend: str = "auto",
        cache: str | Path | None = None,
    ) -> None:
        super().__init__(controller, options, backend=backend, cache=cache)

    @classmethod
    def from_experiment(
        cls,
        experiment: Any,
        *,
        real: Real = "double",
        bake_gains: bool = False,
        math: Math = "portable",
        prefix: str | None = None,
        backend: str = "auto",
        cache: str | Path | None = None,
    ) -> RealtimeController:
        """The controller of ``experiment`` (a :class:`symtdc.experiment.Experiment`),
        exported as ``symtdc codegen`` exports it with the same options.

        Raises
        ------
        symtdc.errors.SymtdcInputError
            For bad experiment or export options, before any CasADi work.
        """
        from symtdc.experiment import Experiment

        if not isinstance(experiment, Experiment):
            got = type(experiment).__name__
            raise TypeError(f"experiment: expected a symtdc.experiment.Experiment, got {got}")
        options = ExportOptions(real=real, bake_gains=bake_gains, math=math, prefix=prefix)
        build.choose_backend(backend)
        controller, _model, _res = experiment.build()  # the CasADi work, once all is checked
        return cls(controller, options, backend=backend, cache=cache)

    @classmethod
    def from_gains(
        cls, path: str | Path, *, backend: str = "auto", cache: str | Path | None = None,
        **options: Any,
    ) -> RealtimeController:  # fmt: skip
        """The controller of a gains file, with ``codegen --gains PATH``'s defaults.

        Parameters
        ----------
        path
            A gains file (:mod:`symtdc.gains_io`); it names its controller.
        options
            Experiment options (``robot="panda"``, ``delay_steps=2``, ``sets={...}``
            ...) and export options (``real``, ``bake_gains``, ``math``, ``prefix``).
            As in ``codegen``, ``measurement`` defaults to ``"difference"`` for
            velocity-free and ``"ideal"`` otherwise.
        """
        from symtdc.experiment import Experiment
        from symtdc.gains_io import read_gains

        export = {k: options.pop(k) for k in EXPORT_KEYS if k in options}
        controller = options.pop("controller", read_gains(path).controller)
        measurement = options.pop("measurement", None) or default_measurement(controller)
        experiment = Experiment.from_fields(
            controller=controller, gains=str(path), measurement=measurement, **options
        )
        return cls.from_experiment(experiment, **export, backend=backend, cache=cache)

    def step(self, y: Any, r: Any, out: np.ndarray | None = None) -> np.ndarray:
        """One sample: tau from the measurement and the reference; the state advances.

        Parameters
        ----------
        y
            The measurement by :attr:`y_layout` (1-D, ``y_layout.size`` entries).
        r
            The reference (q_d, q̇_d, q̈_d) by :attr:`r_layout`.
        out
            Optional array (``n`` entries of :attr:`dtype`, C-contiguous) to write tau
            into instead of a new array.

        Returns
        -------
        numpy.ndarray
            tau (N m), ``n`` entries of :attr:`dtype`.

        Raises
        ------
        RealtimeInputError
            For arrays of the wrong shape.
        RealtimeStepError
            When the C step refuses the sample (a NaN or Inf in, or it would come out);
            the state is then left as it was.
        """
        return self._core.step(y, r, out)  # replaced per instance by the C method

    @property
    def last_code(self) -> int:
        """Return code of the last step (0: OK)."""
        return int(self._core.get_codes()[0])

    def batch(self, K: int, *, nan_on_error: bool = False) -> RealtimeBatch:
        """K independent copies of this controller (same C, same gains), stepped together."""
        return RealtimeBatch(
            self.controller, self.options, K, nan_on_error=nan_on_error,
            backend=self.backend, cache=self.loaded.path.parent.parent, _sources=self.sources,
        )  # fmt: skip


class RealtimeBatch(_Base):
    """K independent controllers of one build, stepped in one call.

    Parameters
    ----------
    controller, options, backend, cache
        As :class:`RealtimeController`.
    K
        Number of controllers.
    nan_on_error
        When a row's step fails: False raises :class:`RealtimeStepError` (after every
        row was stepped); True gives that row NaN torques. Either way the failed row's
        state is left as it was, and :attr:`codes` tells which rows failed.
    """

    @property
    def K(self) -> int:
        """Number of controllers."""
        return self._K

    def step(self, Y: Any, R: Any, out: np.ndarray | None = None) -> np.ndarray:
        """One sample of every controller: Y (K, ny) and R (K, nr) in, tau (K, n) out.

        Row k of Y, R and tau belongs to controller k; see :meth:`RealtimeController.step`.
        """
        return self._core.step_batch(Y, R, out)  # replaced per instance by the C method

    step_batch = step

    @property
    def codes(self) -> np.ndarray:
        """Return code of each row's last step (0: OK), (K,)."""
        return self._core.get_codes()
