"""URDF files are checked in the file's own terms (issue 21, point 3): each bad file is one
line on stderr naming the link or joint, exit 2, before any symbolic work, and nothing
of urdfdom's C++ output reaches stderr."""

from __future__ import annotations

import re

import pytest

from symtdc.cli.main import main

from urdf_support import PAPER_2LINK

pytest.importorskip("pinocchio")

GOOD = PAPER_2LINK.read_text()
INERTIA0 = '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>'
MIMIC = '\n    <mimic joint="joint1" multiplier="1" offset="0"/>\n  </joint>\n  <link name="link2">'


def _edit(old: str, new: str, count: int = 1):
    def f(text: str) -> str:
        assert old in text, old
        return text.replace(old, new, count)

    return f


def _mass2(value: str):
    # the second link's mass only
    def f(text: str) -> str:
        head, _, tail = text.rpartition('<mass value="0.5"/>')
        return f'{head}<mass value="{value}"/>{tail}'

    return f


def _inertia2(attrs: str):
    def f(text: str) -> str:
        head, _, tail = text.rpartition(INERTIA0)
        return f"{head}<inertia {attrs}/>{tail}"

    return f


# (id, edit of the paper's 2-link URDF, what the line must say)
CASES = [
    ("zero-masses", _edit('<mass value="0.5"/>', '<mass value="0"/>', 2),
     "joint 'joint1' moves no mass"),
    ("zero-mass-last-link", _mass2("0"), "joint 'joint2' moves no mass"),
    ("point-mass-on-the-axis",
     _edit('<origin xyz="0.8 0 0" rpy="0 0 0"/>', '<origin xyz="0 0 0" rpy="0 0 0"/>'),
     "joint 'joint2' moves no mass"),  # no inertia about its axis: M22 = 0
    ("nan-mass", _mass2("nan"), "link 'link2' <mass> value: values must be finite"),
    ("inf-mass", _mass2("inf"), "link 'link2' <mass> value: values must be finite"),
    ("negative-mass", _mass2("-0.5"), "link 'link2': mass must be >= 0"),
    ("text-mass", _mass2("heavy"), "link 'link2' <mass> value: expected 1 number"),
    ("nan-inertia", _inertia2('ixx="nan" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"'),
     "link 'link2' <inertia> ixx: values must be finite"),
    ("indefinite-inertia", _inertia2('ixx="-1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"'),
     "link 'link2': inertia is not positive semi-definite"),
    ("triangle-inequality", _inertia2('ixx="1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"'),
     "link 'link2': inertia violates the triangle inequality"),
    ("off-diagonal-indefinite", _inertia2('ixx="1" iyy="1" izz="1" ixy="2" ixz="0" iyz="0"'),
     "link 'link2': inertia is not positive semi-definite"),
    ("zero-axis", _edit('<axis xyz="0 -1 0"/>', '<axis xyz="0 0 0"/>'),
     "joint 'joint1': axis [0.0, 0.0, 0.0] is zero"),
    ("nan-axis", _edit('<axis xyz="0 -1 0"/>', '<axis xyz="0 nan 0"/>'),
     "joint 'joint1' axis: values must be finite"),
    ("short-axis", _edit('<axis xyz="0 -1 0"/>', '<axis xyz="0 1"/>'),
     "joint 'joint1' axis: expected 3 number(s)"),
    ("mimic", _edit('<dynamics damping="0" friction="0.02"/>\n  </joint>\n  <link name="link2">',
                    '<dynamics damping="0" friction="0.02"/>' + MIMIC),
     "joint 'joint2': <mimic> (of joint 'joint1') is not supported"),
    ("no-movable-joint", _edit('type="revolute"', 'type="fixed"', 2),
     "no joint moves (revolute, continuous or prismatic); joints ['joint1', 'joint2'] are fixed"),
    ("floating-joint", _edit('type="revolute"', 'type="floating"'),
     "joint 'joint1': type 'floating' is not supported"),
    ("planar-joint", _edit('type="revolute"', 'type="planar"'),
     "joint 'joint1': type 'planar' is not supported"),
    ("unknown-joint-type", _edit('type="revolute"', 'type="hinge"'),
     "joint 'joint1': unknown type 'hinge'"),
    ("missing-child-link", _edit('<child link="link2"/>', '<child link="link9"/>'),
     "joint 'joint2': child link 'link9' is not a <link> of the file"),
    ("revolute-without-limit",
     _edit('<limit lower="-3.14159" upper="3.14159" effort="50" velocity="20"/>', ""),
     "joint 'joint1': a revolute joint needs a <limit>"),
    ("limits-reversed", _edit('lower="-3.14159" upper="3.14159"', 'lower="1" upper="-1"'),
     "joint 'joint1' <limit>: lower 1 is above upper -1"),
    ("negative-friction", _edit('friction="0.02"', 'friction="-0.02"'),
     "joint 'joint1' <dynamics>: friction must be >= 0"),
    ("nan-damping", _edit('damping="0"', 'damping="nan"'),
     "joint 'joint1' <dynamics> damping: values must be finite"),
    ("duplicate-link", _edit('<link name="base"/>', '<link name="base"/><link name="base"/>'),
     "link 'base' is declared twice"),
    ("not-xml", lambda text: text[: len(text) // 2], "not well-formed XML"),
    ("wrong-root", lambda text: "<model/>", "the root element is <model>, expected <robot>"),
    ("two-roots", _edit('<link name="base"/>', '<link name="base"/><link name="stray"/>'),
     "Pinocchio cannot read it: Failed to find root link"),  # urdfdom's reason, in one line
]  # fmt: skip


@pytest.mark.parametrize(("edit", "needle"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_urdf_is_one_line_naming_the_place(tmp_path, capfd, edit, needle):
    path = tmp_path / "arm.urdf"
    path.write_text(edit(GOOD))
    assert main(["simulate", "--model", f"urdf:{path}", "--time", "0.01", "--quiet"]) == 2
    cap = capfd.readouterr()  # file descriptor 2 too: urdfdom writes there from C++
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in cap.err, cap.err
    assert lines[0].startswith("symtdc: error: URDF ") and needle in lines[0], lines[0]
    assert "urdfdom" not in cap.err and not re.search(r"\.cpp", cap.err)


@pytest.mark.parametrize("command", [["tde", "check"], ["model", "check"]])
@pytest.mark.parametrize(
    ("case", "needle"),
    [("zero-masses", "moves no mass"), ("no-movable-joint", "no joint moves")],
)
def test_other_commands_refuse_the_file_too(tmp_path, capfd, command, case, needle):
    edit = next(c[1] for c in CASES if c[0] == case)
    path = tmp_path / "arm.urdf"
    path.write_text(edit(GOOD))
    assert main([*command, "--model", f"urdf:{path}"]) == 2
    lines = capfd.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], lines


def test_a_directory_is_not_called_a_missing_file(tmp_path, capsys):
    assert main(["simulate", "--model", f"urdf:{tmp_path}", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "is a directory, not a URDF file" in err and "no such file" not in err


def test_a_locked_mimic_joint_is_accepted(tmp_path):
    from symtdc.models.urdf import load_urdf

    path = tmp_path / "arm.urdf"
    path.write_text(next(c[1] for c in CASES if c[0] == "mimic")(GOOD))
    model = load_urdf(path, locked_joints=["joint2"])
    assert model.n == 1


def test_the_good_file_and_the_robots_pass(tmp_path):
    from symtdc.models.urdf.load import check_urdf
    from symtdc.models.urdf.robots import ROBOTS, robot_urdf

    check_urdf(PAPER_2LINK)
    for r in ROBOTS.values():
        check_urdf(robot_urdf(r.name), r.locked)
