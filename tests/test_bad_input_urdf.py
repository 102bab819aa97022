"""The bad-input audit of URDF robots (issue 30, items 1, 2 and 5): trees that are not trees, numbers
beyond what a robot TOML may hold, what is given as the file, and link names in robot references.

Every case: one line ``calsim: error: ...``, exit 2, the working folder unchanged (nothing
written, inputs untouched). Walks that once never returned are run in a child process whose
peak memory is read back, so a regression shows as a failed bound, not a hung suite.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from audit_support import CHILD_TIMEOUT_S, DATA, assert_clean_refusal, snapshot, work  # noqa: F401  (work: a fixture)

LINK_BODY = "<link name='{}'/>"


def urdf(joints, links=None, name="t") -> str:
    """A URDF text: ``joints`` as (name, type, parent, child, xyz, extra XML); links from the joints unless given."""
    if links is None:
        links = list(dict.fromkeys(end for j in joints for end in (j[2], j[3])))
    body = [LINK_BODY.format(n) if not n.startswith("<") else n for n in links]
    for jname, kind, parent, child, xyz, extra in joints:
        limit = "<limit lower='-3' upper='3' effort='1' velocity='1'/>" if kind in ("revolute", "prismatic") and "limit" not in extra else ""
        body.append(
            f"<joint name='{jname}' type='{kind}'><parent link='{parent}'/><child link='{child}'/>"
            f"<origin xyz='{xyz}' rpy='0 0 0'/><axis xyz='0 0 1'/>{limit}{extra}</joint>"
        )
    return f"<robot name='{name}'>" + "".join(body) + "</robot>"


def arm(extra=None, xyz=("0 0 0.4", "0.3 0 0", "0.3 0 0", "0.1 0 0"), kinds=("revolute", "revolute", "revolute", "fixed")):
    """A three-joint arm base -> l1 -> l2 -> l3 -> tool0; ``extra`` maps a joint index to XML added inside it."""
    ends = ["base", "l1", "l2", "l3", "tool0"]
    return [(f"j{i + 1}", kinds[i], ends[i], ends[i + 1], xyz[i], (extra or {}).get(i, "")) for i in range(4)]


def long_chain(n: int) -> list:
    return [(f"j{i}", "revolute", f"l{i}", f"l{i + 1}", "0.01 0 0.01", "") for i in range(n)]


FILES = {
    "good.urdf": urdf(arm()),
    # 1. loops and links with two parents
    "loop.urdf": urdf([*arm(), ("j1x", "revolute", "c", "d", "0 0 0.1", ""), ("j2x", "revolute", "d", "c", "0 0 0.1", "")]),  # the issue's
    "loop-joined.urdf": urdf([*arm(), ("ja", "revolute", "l2", "c", "0 0 0.1", ""), ("j1x", "revolute", "c", "d", "0 0 0.1", ""), ("j2x", "revolute", "d", "c", "0 0 0.1", "")]),
    "loop-only.urdf": urdf([("j1", "revolute", "c", "d", "0 0 0.1", ""), ("j2", "revolute", "d", "c", "0 0 0.1", "")], links=["base", "c", "d"]),
    "self.urdf": urdf([*arm(), ("js", "revolute", "c", "c", "0 0 0.1", "")], links=["base", "l1", "l2", "l3", "tool0", "c"]),
    "three.urdf": urdf([("j1", "revolute", "a", "b", "0 0 1", ""), ("j2", "revolute", "b", "c", "0 0 1", ""), ("j3", "revolute", "c", "a", "0 0 1", "")], links=["base", "a", "b", "c"]),
    "parents.urdf": urdf([*arm(), ("jp", "revolute", "base", "l2", "0 0 0.1", "")]),
    "ghost.urdf": urdf(arm(), links=["base", "l1", "l2", "tool0"]),  # l3 is named by joints only
    "twin-links.urdf": urdf(arm(), links=["base", "l1", "l2", "l3", "tool0", "l2"]),
    "twin-joints.urdf": urdf([*arm(), ("j1", "revolute", "tool0", "x", "0 0 0.1", "")]),
    "branch.urdf": urdf([*arm(), ("jb", "revolute", "l1", "side", "0 0 0.1", "")]),
    # 2. numbers beyond a robot TOML's ranges
    "origin300.urdf": urdf(arm(xyz=("0 0 1e300", "0.3 0 0", "0.3 0 0", "0.1 0 0"))),
    "origin306.urdf": urdf(arm(xyz=("0 0 0.4", "1e306 0 0", "0.3 0 0", "0.1 0 0"))),
    "km.urdf": urdf(arm(xyz=("0 0 0.4", "100000 0 0", "0.3 0 0", "0.1 0 0"))),
    "sum.urdf": urdf([("f1", "fixed", "w", "base", "90 0 0", ""), ("f2", "fixed", "w0", "w", "90 0 0", ""), *arm()]),
    "limit300.urdf": urdf(arm({1: "<limit lower='-1e300' upper='1e300' effort='1' velocity='1'/>"})),
    "limit6.urdf": urdf(arm({2: "<limit lower='-1e6' upper='1e6' effort='1' velocity='1'/>"})),
    "slide.urdf": urdf(arm({2: "<limit lower='0' upper='1e6' effort='1' velocity='1'/>"}, kinds=("revolute", "revolute", "prismatic", "fixed"))),
    "rpy.urdf": urdf(arm()).replace("rpy='0 0 0'", "rpy='0 1e9 0'", 1),
    "mass.urdf": urdf(arm(), links=["base", "<link name='l1'><inertial><mass value='1e9'/></inertial></link>", "l2", "l3", "tool0"]),
    "com.urdf": urdf(arm(), links=["base", "<link name='l1'><inertial><origin xyz='1e9 0 0'/><mass value='1'/></inertial></link>", "l2", "l3", "tool0"]),
    "zero.urdf": urdf(arm(xyz=("0 0 0", "0 0 0", "0 0 0", "0 0 0"))),
    "joints100.urdf": urdf(long_chain(100)),
    "joints10000.urdf": urdf(long_chain(10_000)),
}

A = ["--tip-link", "tool0"]
CASES = [
    # 1. a walk that could run away: refused before it starts, whatever the command
    (["robots", "--urdf", "loop.urdf", "--tip-link", "c"], "the joints form a kinematic loop"),
    (["simulate", "--robot", "loop.urdf", "--tip-link", "c", "--out", "s.csv"], "kinematic loop"),
    (["simulate", "--robot", "loop.urdf", "--tip-link", "tool0", "--out", "s.csv"], "kinematic loop"),  # the loop is off the chain
    (["robots", "--urdf", "loop-joined.urdf", "--tip-link", "d"], "link 'c' has two parents (joints 'ja' and 'j2x')"),
    (["robots", "--urdf", "loop-only.urdf", "--tip-link", "c", "--base-link", "base"], "kinematic loop"),
    (["robots", "--urdf", "self.urdf", "--tip-link", "c"], "kinematic loop (c -> c)"),
    (["robots", "--urdf", "three.urdf", "--tip-link", "a", "--base-link", "base"], "kinematic loop"),
    (["identifiability", "--robot", "loop.urdf", "--tip-link", "c"], "kinematic loop"),
    (["robots", "--urdf", "parents.urdf", "--tip-link", "tool0"], "link 'l2' has two parents (joints 'j2' and 'jp')"),
    (["robots", "--urdf", "ghost.urdf", "--tip-link", "tool0"], "joint 'j3' names link 'l3', which has no <link> element"),
    (["robots", "--urdf", "twin-links.urdf", "--tip-link", "tool0"], "two links are named 'l2'"),
    (["robots", "--urdf", "twin-joints.urdf", "--tip-link", "tool0"], "two joints are named 'j1'"),
    (["robots", "--urdf", "branch.urdf", "--tip-link", "tool0", "--base-link", "side"], "tip link 'tool0' is not below base link 'side'"),
    (["robots", "--urdf", "good.urdf", "--tip-link", "base", "--base-link", "l2"], "it is above it: swap --tip-link and --base-link"),
    (["robots", "--urdf", "good.urdf", "--tip-link", "l2", "--base-link", "l2"], "are both 'l2'; the tip must lie below the base"),
    # 2. numbers a robot TOML may not hold; a joint-count cap; a robot with no length
    (["simulate", "--robot", "origin300.urdf", *A, "--out", "s.csv"], "joint 'j1' origin xyz '0 0 1e300' is beyond 100 m"),
    (["robots", "--urdf", "origin306.urdf", *A], "joint 'j2' origin xyz '1e306 0 0' is beyond 100 m"),
    (["robots", "--urdf", "km.urdf", *A], "is beyond 100 m"),
    (["robots", "--urdf", "sum.urdf", *A, "--base-link", "w0"], "the base translation"),
    (["simulate", "--robot", "limit300.urdf", *A, "--out", "s.csv"], "joint 'j2' limit lower '-1e300' is beyond 62.8319 rad"),
    (["simulate", "--robot", "limit6.urdf", *A, "--out", "s.csv"], "limit lower '-1e6' is beyond"),
    (["simulate", "--robot", "slide.urdf", *A, "--out", "s.csv"], "joint 'j3' limit upper '1e6' is beyond 100 m"),
    (["robots", "--urdf", "rpy.urdf", *A], "origin rpy '0 1e9 0' is beyond"),
    (["robots", "--urdf", "mass.urdf", *A], "link 'l1' mass '1e9' is beyond 100000 kg"),
    (["robots", "--urdf", "com.urdf", *A], "link 'l1' inertial origin xyz '1e9 0 0' is beyond 100 m"),
    (["calibrate", "m.csv", "--robot", "zero.urdf", *A, "--out", "r.json", "--method", "lm", "--quiet"], "has no length"),
    (["robots", "--urdf", "joints100.urdf", "--tip-link", "l100"], "has 100 moving joints; calsim models at most 64"),
    (["simulate", "--robot", "joints10000.urdf", "--tip-link", "l10000", "--out", "s.csv"], "10001 <link> elements, more than the 5000"),
    (["simulate", "--robot", "many.toml", "--out", "s.csv"], "65 [[joint]] tables; calsim models chains of at most 64"),
    (["calibrate", "m.csv", "--robot", "zero.toml", "--out", "r.json", "--method", "lm", "--quiet"], "robot 'zero' has no length"),
    # 5. what is given as the file, said as what it is
    (["robots", "--urdf", "dir.urdf", *A], "'dir.urdf' is a folder, not a file"),
    (["simulate", "--robot", "dir.urdf", *A, "--out", "s.csv"], "is a folder, not a file"),
    (["robots", "--urdf", "/dev/zero", *A], "the URDF file '/dev/zero' is a character device"),
    (["robots", "--urdf", "zero-link.urdf", *A], "(a symbolic link to /dev/zero) is a character device"),
    (["simulate", "--robot", "zero-link.urdf", *A, "--out", "s.csv"], "a character device"),
    (["robots", "--urdf", "fifo.urdf", *A], "is a named pipe (FIFO), not a file"),
    (["simulate", "--robot", "fifo.urdf", *A, "--out", "s.csv"], "is a named pipe (FIFO)"),
    (["robots", "--urdf", "dangling.urdf", *A], "no such URDF file 'dangling.urdf' (a symbolic link to nothing)"),
    (["simulate", "--robot", "dir.toml", "--out", "s.csv"], "the robot file 'dir.toml' is a folder"),
    (["simulate", "--robot", "fifo.toml", "--out", "s.csv"], "the robot file 'fifo.toml' is a named pipe (FIFO)"),
    # 5. link names and file names in robot references
    (["simulate", "--robot", "good.urdf#tip=tool,0", "--out", "s.csv"], "after '#' give tip=LINK[,base=LINK]"),
    (["simulate", "--robot", "good.urdf#tip=tool0,tip=l2", "--out", "s.csv"], "after '#' give tip=LINK"),
    (["simulate", "--robot", "good.urdf", "--tip-link", "tool,0", "--out", "s.csv"], "no link named 'tool,0' (--tip-link)"),
    (["simulate", "--robot", "good.urdf", "--tip-link", "x" * 60_000, "--out", "s.csv"], "(60000 characters)"),
]


@pytest.fixture
def urdfs(work):
    for name, text in FILES.items():
        (work / name).write_text(text)
    toml = (work / "arm.toml").read_text()
    head, _, rows = toml.partition("[[joint]]")
    row = "[[joint]]" + rows.split("[[joint]]")[0]
    (work / "many.toml").write_text(head + row * 65)
    zero = "".join("[[joint]]\na_mm = 0.0\nalpha_deg = 90.0\nd_mm = 0.0\ntheta_offset_deg = 0.0\nmin_deg = -90.0\nmax_deg = 90.0\n\n" for _ in range(6))
    (work / "zero.toml").write_text('name = "zero"\n\n' + zero)
    (work / "dir.urdf").mkdir()
    (work / "dir.toml").mkdir()
    (work / "zero-link.urdf").symlink_to("/dev/zero")
    (work / "dangling.urdf").symlink_to("nowhere.urdf")
    os.mkfifo(work / "fifo.urdf")
    os.mkfifo(work / "fifo.toml")
    return work


@pytest.mark.parametrize("argv, expected", CASES, ids=[" ".join(a)[:70] for a, _ in CASES])
def test_bad_urdf_input_is_refused_cleanly(cli, urdfs, argv, expected):
    """One line, exit 2, no traceback; nothing written and every input (FIFOs never opened) as before."""
    before = snapshot(urdfs)
    res = cli(*argv)
    assert_clean_refusal(res, expected)
    assert len(res.err) < 600  # long user text is shortened, not echoed whole
    assert snapshot(urdfs) == before


@pytest.mark.parametrize("name, tip", [("loop.urdf", "c"), ("joints10000.urdf", "l10000"), ("three.urdf", "a")])
def test_a_loop_or_a_huge_chain_is_refused_in_bounded_memory(urdfs, name, tip):
    """The walks that once grew ~100 MB/s: a child process, its peak resident memory read back."""
    code = (
        "import resource, sys\nfrom calsim.cli.main import main\n"
        "try:\n    main(sys.argv[1:])\nexcept SystemExit as e:\n    code = e.code\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\nsys.exit(code)\n"
    )
    done = subprocess.run([sys.executable, "-c", code, "robots", "--urdf", name, "--tip-link", tip, "--base-link", "base"],
                          capture_output=True, text=True, timeout=CHILD_TIMEOUT_S, cwd=urdfs)
    assert done.returncode == 2, done.stderr
    assert int(done.stdout.split()[-1]) < 600_000  # kB: the interpreter with numpy and the parsed file


def test_a_comma_and_a_hash_in_names_round_trip_through_the_sidecar(cli, work):
    """--tip-link 'tool,0' and a file my#arm.urdf: simulate records the reference, calibrate loads it back."""
    tiago = DATA / "real" / "tiago-mocap" / "tiago_48_schunk.urdf"
    (work / "my#arm.urdf").write_text(tiago.read_text().replace('"wrist_ft_tool_link"', '"tool,0"'))
    res = cli("simulate", "--robot", "my#arm.urdf", "--tip-link", "tool,0", "--errors", "realistic", "--poses", "30", "--noise-mm", "0.01", "--out", "s.csv")
    assert res.code == 0, res.err
    import json

    ref = json.loads((work / "s.json").read_text())["robot"]
    assert ref.endswith("my#arm.urdf#tip=tool%2C0")
    from calsim.models.robot import load_robot

    assert load_robot(ref).links[1] == "tool,0"
    assert load_robot(ref) == load_robot(str(work / "my#arm.urdf"), tip_link="tool,0")
    res = cli("calibrate", "s.csv", "--out", "r.json", "--method", "lm", "--quiet")
    assert res.code == 0, res.err
    res = cli("robots", "--urdf", "my#arm.urdf", "--tip-link", "tool,0")
    assert res.code == 0 and "-> tool,0" in res.out


@pytest.mark.parametrize("name", ["tool,0", "a=b", "x#y", "50%", "%2C", "plain"])
def test_any_link_name_survives_a_robot_reference(name):
    from calsim.models.robot_refs import robot_ref, split_robot_ref

    ref = robot_ref("dir#1/arm.urdf", name, name + "-base")
    assert split_robot_ref(ref) == ("dir#1/arm.urdf", name, name + "-base")
    assert "," not in ref.partition("#tip=")[2].split(",base=")[0]  # the study's comma-separated lists stay splittable


def test_old_references_without_escapes_still_read():
    from calsim.models.robot_refs import split_robot_ref

    assert split_robot_ref("a/kr.urdf#tip=tool0,base=base_link") == ("a/kr.urdf", "tool0", "base_link")
    assert split_robot_ref("a/kr.urdf") == ("a/kr.urdf", None, None)
    assert split_robot_ref("kr10-paper") == ("kr10-paper", None, None)
