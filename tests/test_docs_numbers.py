"""The numbers the docs quote from a worked example are those of a run, checked here.

Each number is read from the doc's own text (so an edit of the doc is checked too) and
compared with a fresh run of the commands the doc shows: it must be the run's value to
the digits the doc prints, |doc − run| <= half a unit of its last digit (a count of
bytes or instructions exactly). A change of the code, the solver or a default that moves
a quoted number fails here, and the doc is updated from the run (issue 21, point 10:
docs/codegen.md's L1 = 771.39 had drifted from what `lmi design` printed).

Pages and runs:

* docs/codegen.md, "From certified gains to firmware: one worked example": the design,
  the two simulations and the float gains (default suite), the Cortex-M4F footprint,
  replay and processor-in-the-loop numbers (slow: QEMU);
* docs/lmi.md §13, the table row of `lmi design --T 10,10 --eta-min 0.01`.
"""

from __future__ import annotations

import json
import re
import shutil
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

from symtdc.cli.main import main

DOCS = Path(__file__).resolve().parents[1] / "docs"

#: superscript digits of the docs' "3.7·10⁻⁸"
_SUP = str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹⁻", "0123456789-")


def section(page: str, heading: str) -> str:
    """The text of ``page`` from ``heading`` to the next heading of its level."""
    text = (DOCS / page).read_text()
    level = heading.split(" ", 1)[0]
    start = text.index(heading)
    rest = text[start + len(heading) :]
    nxt = re.search(rf"^{level} ", rest, flags=re.MULTILINE)
    return rest[: nxt.start()] if nxt else rest


def quoted(text: str, pattern: str) -> list[str]:
    """The groups of ``pattern`` (whitespace in it matches any run of whitespace)."""
    rx = re.sub(r"\\? ", r"\\s+", pattern)
    m = re.search(rx, text)
    assert m is not None, f"the doc no longer says {pattern!r}"
    return list(m.groups())


def to_digits(number: str) -> tuple[float, float]:
    """A number as the doc prints it ("771.39", "3 672", "3.7·10⁻⁸") and half a unit of
    its last digit."""
    s = number.replace(" ", "").replace("\u202f", "").replace("\u2009", "")
    if "·10" in s:
        mant, exp = s.split("·10")
        e = int(exp.translate(_SUP))
        d = Decimal(mant)
        return float(d) * 10.0**e, 0.5 * 10.0 ** (d.as_tuple().exponent + e)
    d = Decimal(s)
    return float(d), 0.5 * 10.0 ** d.as_tuple().exponent


def check(number: str, value: float, what: str) -> None:
    doc, half = to_digits(number)
    assert abs(doc - value) <= half * (1 + 1e-9) + 1e-15 * abs(value), (
        f"{what}: the doc says {number}, the run gives {value!r} (allowed ±{half:g})"
    )


@pytest.fixture(scope="module")
def worked(tmp_path_factory):
    """The worked example's first three commands, run in a fresh folder."""
    work = tmp_path_factory.mktemp("worked")
    old = Path.cwd()
    import os

    os.chdir(work)
    try:
        assert main(["lmi", "design", "--T", "10,10", "--eta-min", "0.01", "--save-gains",
                     "g.json", "--json", "design.json"]) == 0  # fmt: skip
        assert main(["simulate", "--controller", "velocity-free", "--gains", "g.json",
                     "--require-lmi", "--json", "ideal.json", "--quiet"]) == 0  # fmt: skip
        assert main(["simulate", "--controller", "velocity-free", "--gains", "g.json",
                     "--measurement", "difference", "--json", "rel/sim.json",
                     "--quiet"]) == 0  # fmt: skip
    finally:
        os.chdir(old)
    runs = {k: json.loads((work / f).read_text())
            for k, f in (("design", "design.json"), ("ideal", "ideal.json"),
                         ("difference", "rel/sim.json"))}  # fmt: skip
    return work, runs


CODEGEN = "## From certified gains to firmware: one worked example"


def test_codegen_worked_example_design_numbers(worked):
    _, runs = worked
    text = section("codegen.md", CODEGEN)
    d = runs["design"]
    g = d["gains"]
    (t, l1, l2, k1) = quoted(text, r"certifies T = ([\d.]+) I, L1 = ([\d.]+) I, L2 = ([\d.]+) I, "
                                   r"k1 = ([\d.]+) rad/s")  # fmt: skip
    for j in range(2):
        check(t, g["T"][j], f"T_{j + 1}")
        check(l1, g["L1"][j], f"L1_{j + 1}")
        check(l2, g["L2"][j], f"L2_{j + 1}")
    check(k1, g["k1"], "k1")
    eta, decay = quoted(text, r"η = k1 − R = ([\d.]+), decay rate ([\d.]+) 1/s")
    check(eta, d["verification"]["eta"], "eta")
    check(decay, d["verification"]["decay_rate"], "decay rate")
    assert d["check"]["holds"] and d["check"]["sampled_data"]["sampling"]["h"] == 1e-3


def test_codegen_worked_example_simulation_numbers(worked):
    _, runs = worked
    text = section("codegen.md", CODEGEN)
    a, b = quoted(text, r"scenario: e_abs_max ([\d.]+) and ([\d.]+) rad")
    for j, q in enumerate((a, b)):
        check(q, runs["ideal"]["metrics"]["e_abs_max"][j], f"ideal e_abs_max_{j + 1}")
    a, b = quoted(text, r"what the export reads, ([\d.]+) and ([\d.]+) rad")
    for j, q in enumerate((a, b)):
        check(q, runs["difference"]["metrics"]["e_abs_max"][j], f"difference e_abs_max_{j + 1}")


def test_codegen_worked_example_float_gains(worked):
    # what velocity_free_params_default holds: the designed gains rounded to float
    _, runs = worked
    text = section("codegen.md", CODEGEN)
    t, l1a, l1b, l2a, l2b, k1 = quoted(
        text, r"in float: T = ([\d.]+), L1 = ([\d.]+) and ([\d.]+), L2 = ([\d.]+) and "
              r"([\d.]+), k1 = ([\d.]+)\)",
    )  # fmt: skip
    g = runs["design"]["gains"]
    f32 = lambda x: float(np.float32(x))  # noqa: E731
    check(t, f32(g["T"][0]), "float T")
    check(l1a, f32(g["L1"][0]), "float L1_1")
    check(l1b, f32(g["L1"][1]), "float L1_2")
    check(l2a, f32(g["L2"][0]), "float L2_1")
    check(l2b, f32(g["L2"][1]), "float L2_2")
    check(k1, f32(g["k1"]), "float k1")


def test_lmi_md_table_row_of_the_design(worked):
    _, runs = worked
    text = section("lmi.md", "## 13. The sampled-data condition (condition 5)")
    row = quoted(
        text, r"`lmi design --T 10,10 --eta-min 0.01` \(L1 = ([\d.]+), L2 = ([\d.]+), "
              r"k1 = ([\d.]+)\) \| ([\d.]+) \| ([\d.]+) ms \| holds, same P, ([\d.]+) 1/s \| "
              r"([\d.]+) ms \|",
    )  # fmt: skip
    d = runs["design"]
    s5 = d["check"]["sampled_data"]
    check(row[0], d["gains"]["L1"][0], "L1")
    check(row[1], d["gains"]["L2"][0], "L2")
    check(row[2], d["gains"]["k1"], "k1")
    check(row[3], s5["spectral_radius"], "rho(Phi)")
    check(row[4], 1e3 * s5["h_max_spectral"], "h with rho < 1 (ms)")
    check(row[5], s5["verification"]["decay_rate"], "condition 5 decay rate")
    check(row[6], 1e3 * s5["h_max_certificate"], "h of the certificate (ms)")
    assert s5["same_P_as_conditions_1_to_4"]


@pytest.mark.parametrize(
    ("number", "value", "ok"),
    [
        ("771.39", 771.3908, True), ("771.39", 771.3951, False), ("0.0100", 0.010001, True),
        ("0.0100", 0.01006, False), ("3 672", 3672, True), ("3 672", 3673, False),
        ("3.7·10⁻⁸", 3.66e-8, True), ("3.7·10⁻⁸", 3.64e-8, False), ("20", 19.9999999, True),
    ],
)  # fmt: skip
def test_the_comparison_is_to_the_digits_shown(number, value, ok):
    if ok:
        check(number, value, "x")
    else:
        with pytest.raises(AssertionError):
            check(number, value, "x")


@pytest.mark.slow
@pytest.mark.toolchain
def test_codegen_worked_example_firmware_numbers(worked, capsys):
    # the export, its Cortex-M4F object, the replay and 10 s of processor in the loop
    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None:
        pytest.skip("needs arm-none-eabi-gcc and qemu-system-arm")
    work, _ = worked
    import os

    old = Path.cwd()
    os.chdir(work)
    try:
        code = main(["codegen", "--controller", "velocity-free", "--gains", "g.json", "--real",
                     "float", "--target", "cortex-m4f", "--verify", "--pil", "--out", "rel/vf",
                     "--json", "cg.json"])  # fmt: skip
    finally:
        os.chdir(old)
    out = capsys.readouterr().out
    assert code == 0, out
    r = json.loads((work / "cg.json").read_text())
    text = section("codegen.md", CODEGEN)
    text_b, ro, total = quoted(text, r"\.text ([\d ]+) B \+ \.rodata ([\d ]+) B = ([\d ]+) B")
    sec = r["cortex_m4f"]["sections"]
    check(text_b, sec[".text"], ".text")
    check(ro, sec[".rodata"], ".rodata")
    check(total, sec[".text"] + sec[".rodata"], "flash")
    static, measured = quoted(text, r"(\d+) B of stack \(static; (\d+) B measured\)")
    check(static, r["cortex_m4f"]["stack"], "static stack")
    used = quoted(out, r"stack used (\d+) B \(measured\)")[0]
    check(measured, float(used), "measured stack")
    lo, hi = quoted(text, r"(\d+) to (\d+) instructions per step")
    check(lo, r["replay"]["instructions"]["min"], "instructions min")
    check(hi, r["replay"]["instructions"]["max"], "instructions max")
    assert r["replay"]["identical"]
    pil = r["pil"]["e_abs_max"]
    m1, m2, s1, s2 = quoted(text, r"gives e_abs_max ([\d.]+) and ([\d.]+) rad against "
                                  r"([\d.]+) and ([\d.]+) in the host")  # fmt: skip
    for j, (m, s) in enumerate(((m1, s1), (m2, s2))):
        check(m, pil["mcu"][j], f"PIL e_abs_max_{j + 1}")
        check(s, pil["simulation"][j], f"host e_abs_max_{j + 1}")
    sci = r"([\d.·⁰¹²³⁴⁵⁶⁷⁸⁹⁻]+)"  # 3.7·10⁻⁸
    pattern = f"deviations {sci} and {sci} rad for a tolerance of {sci} and {sci}"
    d1, d2, t1, t2 = quoted(text, pattern)
    for j, (dv, tv) in enumerate(((d1, t1), (d2, t2))):
        check(dv, pil["deviation"][j], f"PIL deviation_{j + 1}")
        check(tv, pil["tolerance"][j], f"PIL tolerance_{j + 1}")
