"""The generated C on a Cortex-M4F: float purity by nm, no mutable static data, replay
bit for bit against the host build, instruction counting, and the closed loop on the
emulated MCU (processor in the loop) against the host double simulation."""

from __future__ import annotations

import re
import subprocess

import numpy as np
import pytest
from codegen_support import require_arm, require_host_gcc, require_qemu

from symtdc.codegen.benchmark import measure
from symtdc.codegen.ctext import APPROX_FUNCTIONS
from symtdc.codegen.export import export_controller
from symtdc.codegen.host import HostController
from symtdc.codegen.options import ExportOptions
from symtdc.codegen.pil import PilSettings, build_pil, parse_pil, pil_tolerance, run_pil
from symtdc.codegen.replay import decode, record, replay
from symtdc.codegen.toolchain import compile_controller, double_symbols, run_host
from symtdc.controllers import CONTROLLER_NAMES, build_controller

pytestmark = pytest.mark.toolchain

#: what a soft-float double operation or a double libm call looks like to nm
DOUBLE_NM = re.compile(r"^(__aeabi_d\w+|__aeabi_\w+2d|sin|cos|exp|log|pow|sqrt|fmin|fmax|fabs)$")


def _nm_undefined(arm, obj) -> list[str]:  # type: ignore[no-untyped-def]
    out = subprocess.run([arm.nm, "-u", str(obj)], capture_output=True, text=True, check=True)
    return [line.split()[-1] for line in out.stdout.splitlines() if line.strip()]


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
@pytest.mark.parametrize("bake", [False, True])
def test_float_object_is_single_precision_only(tmp_path, name, bake):
    arm = require_arm()
    ex = export_controller(
        build_controller(name), tmp_path, ExportOptions(real="float", bake_gains=bake)
    )
    obj = compile_controller(ex.c_sources, tmp_path / "o", ex.prefix, True)
    undefined = _nm_undefined(arm, obj.path)
    assert [s for s in undefined if DOUBLE_NM.match(s)] == []
    assert double_symbols(obj.undefined) == []
    # no mutable static data: nothing in .data or .bss of the controller code
    assert obj.sections[".data"] == 0 and obj.sections[".bss"] == 0


def test_the_purity_check_can_fail(tmp_path):
    """A double build needs soft-float helpers, and both checks see them."""
    arm = require_arm()
    ex = export_controller(build_controller("tdc"), tmp_path, ExportOptions(real="double"))
    obj = compile_controller(ex.c_sources, tmp_path / "o", ex.prefix, False)
    assert any(DOUBLE_NM.match(s) for s in _nm_undefined(arm, obj.path))
    assert "__aeabi_dmul" in double_symbols(obj.undefined)


def test_section_sizes_agree_with_berkeley_size(tmp_path):
    arm = require_arm()
    ex = export_controller(build_controller("velocity-free"), tmp_path, ExportOptions(real="float"))
    obj = compile_controller(ex.c_sources, tmp_path / "o", ex.prefix, True)
    out = subprocess.run([arm.size, str(obj.path)], capture_output=True, text=True, check=True)
    text, data, bss = (int(v) for v in out.stdout.splitlines()[1].split()[:3])
    assert text == obj.sections[".text"] + obj.sections[".rodata"]
    assert (data, bss) == (obj.sections[".data"], obj.sections[".bss"])
    # the unused CasADi helpers (_n_in, _name_in, ...) are gone from the measured object
    whole = 0
    for o in (tmp_path / "o").glob("velocity_free*.o"):
        if o != obj.path:
            sizes = subprocess.run([arm.size, "-A", str(o)], capture_output=True, text=True)
            whole += sum(
                int(line.split()[1])
                for line in sizes.stdout.splitlines()
                if line.startswith(".text")
            )
    assert 0 < obj.sections[".text"] < whole


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
@pytest.mark.parametrize("real", ["float", "double"])
def test_replay_on_the_mcu_is_bit_exact(tmp_path, printed, name, real):
    require_qemu()
    require_host_gcc()
    c = build_controller(name)
    ex = export_controller(c, tmp_path / "src", ExportOptions(real=real))
    rec = record(c, printed, samples=300)
    res = replay(ex, rec, tmp_path / "replay")
    # Bit for bit unless the kernel calls a libm function whose result the C standard
    # leaves to the library: in double that is the platform libm (glibc on the host,
    # newlib on the MCU), e.g. pd-gravity's cos, and the two may differ in the last bit.
    # pow stays exact here: with gamma = 1/2 both return the correctly rounded sqrt.
    libm = real == "double" and bool(ex.kernel.math_functions & APPROX_FUNCTIONS - {"pow"})
    assert res.identical or libm, f"first difference at step {res.first_difference}"
    assert len(res.mcu.tau_hex) == rec.samples and (res.mcu.codes == 0).all()
    # a third path: the same inputs through the ctypes host build, stepped from Python
    host = HostController(ex, tmp_path / "lib")
    Y, R = (np.asarray(a, host.dtype).astype(float) for a in (rec.Y, rec.R))
    z, steps = host.init(), []
    for k in range(rec.samples):
        steps.append(host.step(z, Y[:, k], R[:, k]))
        z = steps[-1].z
    taus = np.array([s.tau for s in steps]).T
    np.testing.assert_array_equal([s.code for s in steps], res.mcu.codes)
    mcu_tau = np.array([decode(t, real) for t in res.mcu.tau_hex]).T
    mcu_z = decode(res.mcu.z_hex, real)
    if libm:  # a few ulp of the largest torque: one last-bit difference in cos, scaled
        ulp = np.spacing(np.abs(taus).max())
        np.testing.assert_allclose(mcu_tau, taus, rtol=0, atol=4 * ulp)
        np.testing.assert_allclose(mcu_z, z, rtol=0, atol=4 * ulp)
    else:
        np.testing.assert_array_equal(mcu_tau, taus)
        np.testing.assert_array_equal(mcu_z, z)
    # the instruction counter measures a function of exactly 100 instructions as 100
    assert res.mcu.known_instructions() == 100
    assert res.instructions()["min"] > 50


def test_instructions_grow_with_the_work(tmp_path, printed):
    """Baked gains fold constants: fewer CasADi operations and fewer instructions."""
    require_qemu()
    c = build_controller("velocity-free")
    rec = record(c, printed, samples=50)
    counts = {}
    for bake in (False, True):
        ex = export_controller(
            c, tmp_path / str(bake), ExportOptions(real="float", bake_gains=bake)
        )
        counts[bake] = (
            ex.kernel.ops.arithmetic,
            replay(ex, rec, tmp_path / f"r{bake}").instructions(),
        )
    assert counts[True][0] < counts[False][0]
    assert counts[True][1]["mean"] < counts[False][1]["mean"]


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_processor_in_the_loop(tmp_path, printed, name):
    """The whole closed loop in float on the emulated M4F: the same bytes as the host
    float build, and e_abs_max within the stated tolerance of the host double simulation
    (or, for a loop that diverges, divergence at the same sample)."""
    require_qemu()
    require_host_gcc()
    c = build_controller(name)
    ex = export_controller(c, tmp_path / "f", ExportOptions(real="float"))
    dx = export_controller(c, tmp_path / "d", ExportOptions(real="double"))
    res = run_pil(ex, printed, tmp_path / "pil", PilSettings(time=10.0), double_export=dx)
    assert res.mcu_matches_host
    assert res.passed, res.as_dict()
    # the same C program in double on the host is the CasADi simulation
    assert res.host_double is not None
    np.testing.assert_allclose(res.host_double.e_abs_max, res.simulation.e_abs_max, rtol=1e-12)
    assert res.host_double.samples == res.simulation.samples


def test_pil_tolerance_catches_a_one_percent_gain_error(tmp_path, printed):
    """The tolerance is tight enough to see a wrong gain: gains 1 % off on the target."""
    require_host_gcc()
    c = build_controller("tdc")
    wrong = build_controller("tdc", gains=c.gains.from_p(c.p * 1.01))
    ex = export_controller(wrong, tmp_path / "f", ExportOptions(real="float"))
    exe, _ = build_pil(ex, printed, tmp_path / "b", PilSettings(time=10.0), mcu=False)
    run = parse_pil(run_host(exe), "float")
    from symtdc.codegen.pil import simulation_metrics

    right = simulation_metrics(export_controller(c, tmp_path / "c"), printed, PilSettings())
    assert np.any(np.abs(run.e_abs_max - right.e_abs_max) > pil_tolerance(right.e_abs_max))


def test_footprint_row_against_independent_numbers(tmp_path):
    require_qemu()
    row = measure("tdc", ExportOptions(real="float"), tmp_path, samples=50)
    ex = export_controller(build_controller("tdc"), tmp_path / "again", ExportOptions(real="float"))
    assert row.casadi_ops == ex.kernel.ops.arithmetic
    assert (row.work_arg, row.work_res) == (4, 2)
    assert row.flash == row.text + row.rodata + row.data and row.ram == row.data + row.bss
    assert row.instructions_min <= row.instructions_mean <= row.instructions_max
    assert row.replay_bit_exact and row.double_symbols == []
    assert 0 < row.stack_measured <= row.stack  # touched words never exceed the frames


def test_encoder_only_velocity_free_meets_the_footprint_targets(tmp_path, printed):
    """The default velocity-free export reads q alone (the differences and their history
    are in the C state), stays within the targets, and passes PIL against the host
    simulation with the same measurement."""
    require_qemu()
    from symtdc.codegen.benchmark import targets

    row = measure("velocity-free", ExportOptions(real="float"), tmp_path / "fp", samples=200)
    assert row.measurement == "difference"
    met = {t["target"]: (t["value"], t["met"]) for t in targets([row])}
    assert set(met) == {"instructions", "flash", "stack"}
    assert all(ok for _, ok in met.values()), met
    c = build_controller("velocity-free", measurement="difference")
    assert c.y_layout.names == ("q",) and "q_hist" in c.z_layout.names
    ex = export_controller(c, tmp_path / "f", ExportOptions(real="float"))
    res = run_pil(ex, printed, tmp_path / "pil", PilSettings(time=10.0))
    assert res.passed and res.mcu_matches_host, res.as_dict()
