"""Replay: the controller alone, fed a recorded input sequence, on the MCU and on the
host, compared bit for bit; and the instruction count per step on the emulated M4.

The inputs come from a host double closed-loop simulation (the simulator's own
horizon Function), rounded once to the export's real type and written into the program
as exact hexadecimal literals, so host and MCU get the same bits. The same C program
(``c/replay_main.c``) is built with the host gcc and with arm-none-eabi-gcc, both with
``-ffp-contract=off``, and both print the bytes of tau at every step and of z at the end.

Instructions are counted under QEMU ``-icount shift=10``: each instruction advances
virtual time by 1024 ns, SysTick counts 25.6 ticks per instruction, so the ticks between
two SysTick reads around a call give its instruction count exactly after rounding. The
program calibrates itself: the ticks of a loop of known length give ticks per
instruction, an empty function called the same way gives the overhead of the call site,
and a function of exactly 100 instructions must come out as 100.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from symtdc.codegen import flags
from symtdc.codegen.capi import PACKAGE, literals
from symtdc.codegen.errors import TargetRunError
from symtdc.codegen.export import Export
from symtdc.codegen.toolchain import build_programs, run_firmware, run_host
from symtdc.controllers.base import Controller
from symtdc.layout import read_sensors
from symtdc.models.base import RobotModel
from symtdc.params import ArmParams
from symtdc.reference import Reference
from symtdc.simulation import SimSettings, build_closed_loop
from symtdc.toolchain import render

ICOUNT_SHIFT = 10
EMPTY_INSTRUCTIONS = 2
SPIN_DIFFERENCE = 2 * 10000  # symtdc_spin(20000) - symtdc_spin(10000) instructions


@dataclass(frozen=True)
class Recording:
    """A closed-loop input sequence for a controller: y_k and r_k as columns.

    A loop that diverges is recorded up to the sample before it left the divergence
    limit, so a recording may be shorter than asked for.
    """

    Y: np.ndarray
    R: np.ndarray

    @property
    def samples(self) -> int:
        """Number of steps."""
        return int(self.Y.shape[1])


def record(
    controller: Controller,
    model: RobotModel,
    params: ArmParams | None = None,
    samples: int = 1000,
    reference: Reference | None = None,
    settings: SimSettings | None = None,
) -> Recording:
    """Run the host double closed loop and keep what the controller was fed."""
    settings = settings or SimSettings(time=samples * controller.h, h=controller.h)
    params = params or ArmParams.default(controller.n)
    reference = reference or Reference.sine(controller.n)
    loop = build_closed_loop(controller, model, reference, settings)
    s0 = loop.initial_state(params)
    U = loop.inputs()[:, :samples]
    S, T = (
        np.asarray(a)
        for a in loop.step.mapaccum("rec", U.shape[1])(s0, U, controller.p, params.pack())
    )
    states = np.hstack([s0[:, None], S[:, :-1]])
    tr = loop.trace.unpack(T)
    measured = {"q": tr["q_meas"].T, "dq": tr["dq"].T, "a_prev": states[loop.state.slice("a_prev")]}
    blocks = read_sensors(controller.y_layout, measured)
    Y = np.vstack(blocks) if blocks else np.zeros((0, U.shape[1]))
    R = np.vstack([np.asarray(v) for v in reference.fn.map(U.shape[1])(U[0])])
    # keep the samples before the loop diverged (the inputs after it are not a trajectory)
    x = loop.plant_state(states)
    ok = np.isfinite(Y).all(axis=0) & (np.abs(x) <= settings.divergence_limit).all(axis=0)
    keep = int(np.argmin(ok)) if not ok.all() else ok.size
    return Recording(Y[:, :keep], R[:, :keep])


def _rows(M: np.ndarray, real: str) -> dict[str, Any]:
    """The rows of a C array of the columns of ``M`` (one sample per row)."""
    return {"width": max(M.shape[0], 1), "lines": [literals(col, real) for col in M.T]}


def replay_config(export: Export, rec: Recording, p: np.ndarray | None = None) -> str:
    """Text of ``replay_config.h`` for ``export`` and the recording."""
    real = export.options.real
    return render(
        PACKAGE,
        "replay_config.h.j2",
        P=export.prefix,
        samples=rec.samples,
        p=literals(export.controller.p if p is None else p, real),
        Y=_rows(rec.Y, real),
        R=_rows(rec.R, real),
    )


@dataclass(frozen=True)
class ReplayRun:
    """What one replay program printed."""

    codes: np.ndarray
    ticks: np.ndarray
    tau_hex: list[str]
    z_hex: str
    calibration: tuple[int, int, int, int] | None
    stack: tuple[int, int] | None = None

    def stack_bytes(self) -> int | None:
        """Stack the steps used on the MCU, beyond an empty call (measured)."""
        return None if self.stack is None else self.stack[1] - self.stack[0]

    def _per_tick(self) -> tuple[float, int, int]:
        """(ticks per instruction, ticks of the empty call, ticks of the known function)."""
        if self.calibration is None:
            raise TargetRunError("this run has no calibration (host run?)")
        spin1, spin2, empty, known = self.calibration
        return (spin2 - spin1) / SPIN_DIFFERENCE, empty, known

    def instructions(self) -> np.ndarray:
        """Instructions of each step call (needs the MCU calibration)."""
        ratio, empty, _known = self._per_tick()
        return np.rint((self.ticks - empty) / ratio).astype(int) + EMPTY_INSTRUCTIONS

    def known_instructions(self) -> int:
        """The 100-instruction calibration function as measured (must be 100)."""
        ratio, empty, known = self._per_tick()
        return round((known - empty) / ratio) + EMPTY_INSTRUCTIONS


def parse_replay(text: str) -> ReplayRun:
    """Parse the output of ``replay_main.c``."""
    codes, ticks, taus, z, cal, stack = [], [], [], "", None, None
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "S":
            codes.append(int(parts[2]))
            ticks.append(int(parts[3]))
            taus.append(parts[4] if len(parts) > 4 else "")
        elif parts[0] == "Z":
            z = parts[1] if len(parts) > 1 else ""
        elif parts[0] == "C":
            cal = tuple(int(v) for v in parts[1:5])
        elif parts[0] == "M":
            stack = (int(parts[1]), int(parts[2]))
    return ReplayRun(np.array(codes), np.array(ticks), taus, z, cal, stack)  # type: ignore[arg-type]


def decode(hex_text: str, real: str) -> np.ndarray:
    """Values from the bytes a program printed (little endian)."""
    return np.frombuffer(bytes.fromhex(hex_text), dtype="<f4" if real == "float" else "<f8")


@dataclass(frozen=True)
class ReplayResult:
    """Host and MCU replays of the same inputs.

    Attributes
    ----------
    host, mcu
        What each printed.
    identical
        Every return code, every tau and the final z are the same bytes.
    first_difference
        The first step whose output differs, or ``None``.
    """

    host: ReplayRun
    mcu: ReplayRun
    identical: bool
    first_difference: int | None

    def instructions(self) -> dict[str, float]:
        """Instructions per step on the M4: min, mean, max over the replay."""
        counts = self.mcu.instructions()
        return {"min": int(counts.min()), "mean": float(counts.mean()), "max": int(counts.max())}


def replay(
    export: Export, rec: Recording, build_dir: Path, opt: tuple[str, ...] = flags.OPT
) -> ReplayResult:
    """Replay ``rec`` through ``export`` on the host and on the emulated M4F."""
    build_dir.mkdir(parents=True, exist_ok=True)
    (build_dir / "replay_config.h").write_text(replay_config(export, rec))
    exe, elf = build_programs(export, build_dir, "replay", [], opt)
    host = parse_replay(run_host(exe))
    mcu = parse_replay(run_firmware(elf, icount_shift=ICOUNT_SHIFT))
    pairs = enumerate(zip(host.tau_hex, mcu.tau_hex, host.codes, mcu.codes, strict=False))
    first = next((k for k, (a, b, c, d) in pairs if a != b or c != d), None)
    same = (
        first is None
        and len(host.tau_hex) == len(mcu.tau_hex) == rec.samples
        and host.z_hex == mcu.z_hex
    )
    if first is None and not same:
        first = len(host.tau_hex)
    return ReplayResult(host, mcu, same, first)
