"""A URDF robot as a calsim Robot: the serial chain from a base link to a tip link, as standard DH.

Reading (the standard library's ElementTree; nothing is tokenised by hand): the links and joints
of ``<robot>``, each joint's ``<origin xyz rpy>`` (metres, URDF's fixed-axis roll-pitch-yaw, which
is docs/design.md's rotation convention Rz Ry Rx), ``<axis>``, ``<limit lower upper>`` and
``<mimic>``, each link's ``<inertial>`` (mass, centre-of-mass origin). The measured chain is
the path of joints from ``base_link`` (default the tree's root) down to ``tip_link``:

- fixed joints are folded into the placement of the next moving joint (or into the tip);
- revolute, continuous (range -180..180 deg) and prismatic joints are kept, with their axis
  directions and limits; a prismatic joint's variable is in mm (URDF metres x 1000);
- planar and floating joints, and mimic joints, on the chain are refused (InputError);
- each moving joint carries the inertials of every link rigidly attached after it up to the
  next chain joint (side branches at their zero position included), lumped into one mass and
  centre of mass in its DH frame i (models/masses.py reads them).

The chain becomes a standard-DH table, which is exact for any serial chain of one-axis joints:
DH frame i-1 has its z axis on joint i's axis (z = the URDF axis direction, so every sign is +1)
and its origin on that axis; x_i runs along the common normal of axes i and i+1 (for parallel
axes through o_{i-1}, so d_i = 0; for intersecting axes along z_{i-1} x z_i). Frame 0's origin is
the point of axis 1 nearest the base link's origin, its x the base link's x made perpendicular
to axis 1 (y if x is along the axis); frame J sits on axis J at the foot of the tip link's
origin, its x the tip link's x made perpendicular (then y, then x_{J-1}), so a tip on the last
axis needs no flange translation. What the DH table cannot hold is carried by two rigid
transforms of the Robot: ``base`` (DH frame 0 in the base link frame) and ``flange`` (the tip
link frame in DH frame J); the default target is the tip link's origin.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calsim.files.documents import read_bounded_text
from calsim.files.exceptions import InputError
from .robot import MAX_ANGLE_DEG, MAX_JOINTS, MAX_MASS_KG, Joint, Robot, check_reach, check_robot_ranges
from .robot_frames import MAX_LENGTH_MM
from .transforms import placement
from .urdf_checks import check_tree, check_urdf_path, is_above, link_names, names_list, short

MM_PER_M = 1000.0
MOVING = ("revolute", "continuous", "prismatic")
REFUSED = ("planar", "floating")
CONTINUOUS_RANGE_RAD = (-math.pi, math.pi)  # a continuous joint's sampling range: one full turn
PARALLEL_SIN = 1e-10  # |z_{i-1} x z_i| below this: the axes are parallel (exact URDF axes are, to ~1e-16)
MEETS_MM = 1e-9  # common-normal length below this: the axes intersect (or coincide)
SNAP_MM = 1e-12  # lengths below this are rounding residue (and -0.0): written as 0
MAX_ANGLE_RAD = math.radians(MAX_ANGLE_DEG)  # a robot TOML's angle range (models/robot.py), for rpy and limits


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str  # the URDF type
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) child joint frame in the parent link frame, mm
    axis: np.ndarray  # (3,) unit, in the joint frame
    lower: float  # rad, or mm for prismatic joints
    upper: float
    mimic: bool


@dataclass(frozen=True)
class Chain:
    """The measured chain: moving joints, each with the fixed placement before it, and the tip."""

    robot_name: str
    base_link: str
    tip_link: str
    joints: tuple[UrdfJoint, ...]  # the moving joints, base to tip
    placements: tuple[np.ndarray, ...]  # (4, 4) joint i's frame in joint i-1's moved frame (the base link for i = 1), mm
    tip: np.ndarray  # (4, 4) the tip link frame in the last joint's moved frame, mm
    masses: tuple[tuple[float, np.ndarray], ...] | None  # per joint: (kg, com (3,) mm in the joint's moved frame), or None

    def tip_pose(self, q: np.ndarray) -> np.ndarray:
        """(N, 4, 4) the tip link frame in the base link frame, mm, at joint variables q (N, J) rad / mm."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out = np.broadcast_to(np.eye(4), (len(q), 4, 4)).copy()
        for i, (joint, place) in enumerate(zip(self.joints, self.placements)):
            out = out @ place @ _motion(joint, q[:, i])
        return out @ self.tip

    def zero_frames(self) -> list[np.ndarray]:
        """(4, 4) each moving joint's frame in the base link frame at q = 0, mm."""
        out, pose = [], np.eye(4)
        for place in self.placements:
            pose = pose @ place
            out.append(pose)
        return out


def _motion(joint: UrdfJoint, q: np.ndarray) -> np.ndarray:
    """(N, 4, 4) the joint's motion by q about / along its axis (Rodrigues for a turn)."""
    n = len(q)
    out = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    u = joint.axis
    if joint.kind == "prismatic":
        out[:, :3, 3] = q[:, None] * u
        return out
    k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    out[:, :3, :3] = np.eye(3) + np.sin(q)[:, None, None] * k + (1 - np.cos(q))[:, None, None] * (k @ k)
    return out


# ---- reading the file ------------------------------------------------------------------------


def _floats(text: str | None, n: int, what: str, source: str, default: tuple[float, ...], bound: float | None = None, unit: str = "") -> np.ndarray:
    """(n,) the numbers of an attribute; each within +-``bound`` (in the attribute's own unit) when given."""
    if text is None:
        return np.array(default, dtype=float)
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        raise InputError(f"{source}: {what} must be {n} numbers, got {short(text)!r}") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise InputError(f"{source}: {what} must be {n} finite numbers, got {short(text)!r}")
    if bound is not None and any(abs(v) > bound for v in values):
        raise InputError(f"{source}: {what} {short(text)!r} is beyond {bound:g} {unit}, more than a robot file may hold (models/robot.py)")
    return np.array(values)



def _origin(element, what: str, source: str) -> np.ndarray:
    """(4, 4) of an element's <origin xyz rpy> (absent: the identity), translation in mm."""
    origin = element.find("origin")
    xyz = _floats(None if origin is None else origin.get("xyz"), 3, f"{what} origin xyz", source, (0.0, 0.0, 0.0), MAX_LENGTH_MM / MM_PER_M, "m")
    rpy = _floats(None if origin is None else origin.get("rpy"), 3, f"{what} origin rpy", source, (0.0, 0.0, 0.0), MAX_ANGLE_RAD, "rad")
    return placement(np.concatenate([xyz * MM_PER_M, rpy]))


def _read_joint(element, source: str) -> UrdfJoint:
    name = element.get("name")
    if not name:
        raise InputError(f"{source}: a <joint> has no name")
    where = f"joint {name!r}"
    kind = element.get("type", "")
    parent, child = element.find("parent"), element.find("child")
    if parent is None or child is None or not parent.get("link") or not child.get("link"):
        raise InputError(f"{source}: {where} needs <parent link=...> and <child link=...>")
    axis = _floats(element.find("axis").get("xyz") if element.find("axis") is not None else None, 3, f"{where} axis", source, (1.0, 0.0, 0.0))
    lower = upper = 0.0
    if kind in MOVING:
        norm = float(np.linalg.norm(axis))
        if norm < 1e-12:
            raise InputError(f"{source}: {where} has a zero axis")
        axis = axis / norm
        if kind == "continuous":
            lower, upper = CONTINUOUS_RANGE_RAD
        else:
            limit = element.find("limit")
            scale = MM_PER_M if kind == "prismatic" else 1.0
            bound, unit = (MAX_LENGTH_MM / MM_PER_M, "m") if kind == "prismatic" else (MAX_ANGLE_RAD, "rad")
            lower = _floats(None if limit is None else limit.get("lower"), 1, f"{where} limit lower", source, (0.0,), bound, unit)[0] * scale
            upper = _floats(None if limit is None else limit.get("upper"), 1, f"{where} limit upper", source, (0.0,), bound, unit)[0] * scale
    return UrdfJoint(name, kind, parent.get("link"), child.get("link"), _origin(element, where, source), axis, float(lower), float(upper), element.find("mimic") is not None)


def _read_inertial(link, source: str) -> tuple[float, np.ndarray] | None:
    inertial = link.find("inertial")
    if inertial is None:
        return None
    mass = inertial.find("mass")
    value = _floats(None if mass is None else mass.get("value"), 1, f"link {link.get('name')!r} mass", source, (0.0,), MAX_MASS_KG, "kg")[0]
    if value < 0:
        raise InputError(f"{source}: link {link.get('name')!r} has a negative mass")
    return float(value), _origin(inertial, f"link {link.get('name')!r} inertial", source)[:3, 3]


def read_chain(path: str | Path, tip_link: str | None, base_link: str | None = None) -> Chain:
    """The chain from ``base_link`` (default the root) to ``tip_link`` of the URDF file at ``path``."""
    source = str(path)
    check_urdf_path(path)
    text = read_bounded_text(path, "URDF file")  # size-checked before reading (files/limits.py)
    try:
        root = ET.fromstring(text)
    except (ET.ParseError, RecursionError) as exc:
        raise InputError(f"{source}: not a URDF file (XML: {exc})") from None
    if root.tag != "robot":
        raise InputError(f"{source}: not a URDF file (the root element is <{short(root.tag, 40)}>, not <robot>)")
    links = link_names(root, source)
    joints = [_read_joint(j, source) for j in root.findall("joint")]
    by_child = check_tree(links, joints, source)
    roots = [name for name in links if name not in by_child]
    if not tip_link:
        leaves = [name for name in links if name not in {j.parent for j in joints}]
        raise InputError(f"{source}: a URDF robot needs --tip-link NAME, the measured link (leaf links: {names_list(leaves)})")
    for name, what in ((tip_link, "tip"), (base_link, "base")):
        if name is not None and name not in links:
            raise InputError(f"{source}: no link named {short(name, 80)!r} (--{what}-link); links: {names_list(links)}")
    if tip_link == base_link:
        raise InputError(f"{source}: --tip-link and --base-link are both {short(tip_link, 80)!r}; the tip must lie below the base")
    if base_link is None:
        if len(roots) != 1:
            raise InputError(f"{source}: the URDF has {len(roots)} root links ({names_list(roots)}); choose one with --base-link")
        base_link = roots[0]
    path_joints: list[UrdfJoint] = []
    link = tip_link
    while link != base_link:  # ends: the joints form a tree (check_tree)
        if link not in by_child:
            above = is_above(by_child, tip_link, base_link)
            raise InputError(
                f"{source}: tip link {short(tip_link, 80)!r} is not below base link {short(base_link, 80)!r}"
                + ("; it is above it: swap --tip-link and --base-link" if above else "")
            )
        path_joints.append(by_child[link])
        link = by_child[link].parent
    path_joints.reverse()
    count = sum(j.kind in MOVING for j in path_joints)
    if count > MAX_JOINTS:
        raise InputError(f"{source}: the chain {short(base_link, 40)} -> {short(tip_link, 40)} has {count} moving joints; calsim models at most {MAX_JOINTS}")
    moving, placements, pending = [], [], np.eye(4)
    for joint in path_joints:
        if joint.kind in REFUSED:
            raise InputError(f"{source}: joint {joint.name!r} on the chain is {joint.kind}; calsim models revolute, continuous and prismatic joints")
        if joint.kind not in MOVING + ("fixed",):
            raise InputError(f"{source}: joint {joint.name!r} has an unknown type {joint.kind!r}")
        if joint.kind == "fixed":
            pending = pending @ joint.origin
            continue
        if joint.mimic:
            raise InputError(f"{source}: joint {joint.name!r} on the chain mimics another joint; calsim needs independent joints")
        if not joint.lower < joint.upper:
            raise InputError(f"{source}: joint {joint.name!r} has no range (<limit lower={joint.lower:g} upper={joint.upper:g}>)")
        moving.append(joint)
        placements.append(pending @ joint.origin)
        pending = np.eye(4)
    if len(moving) < 2:
        raise InputError(f"{source}: the chain {base_link} -> {tip_link} has {len(moving)} moving joint(s); calsim needs at least two")
    masses = _lumped_masses(links, joints, moving, source)
    name = root.get("name") or Path(source).stem
    return Chain(name, base_link, tip_link, tuple(moving), tuple(placements), pending, masses)


def _lumped_masses(links: dict, joints: list[UrdfJoint], moving: list[UrdfJoint], source: str):
    """Per moving joint: the mass (kg) and centre of mass (mm, in the joint's moved frame) of every
    link it carries up to the next chain joint; None when no link has an <inertial>."""
    inertials = {name: _read_inertial(link, source) for name, link in links.items()}
    if not any(v is not None for v in inertials.values()):
        return None
    children: dict[str, list[UrdfJoint]] = {}
    for joint in joints:
        children.setdefault(joint.parent, []).append(joint)
    stops = {j.name for j in moving}
    out = []
    for joint in moving:
        total, moment = 0.0, np.zeros(3)
        stack = [(joint.child, np.eye(4))]  # links with their pose in the joint's moved frame (side branches at q = 0)
        while stack:
            link, pose = stack.pop()
            inertial = inertials.get(link)
            if inertial is not None:
                total += inertial[0]
                moment += inertial[0] * (pose[:3, :3] @ inertial[1] + pose[:3, 3])
            stack.extend((c.child, pose @ c.origin) for c in children.get(link, []) if c.name not in stops)
        out.append((total, moment / total if total > 0 else np.zeros(3)))
    return tuple(out)


# ---- the chain as standard DH ----------------------------------------------------------------


def _angle(u: np.ndarray, v: np.ndarray, about: np.ndarray) -> float:
    """Signed angle from u to v about ``about`` (all unit, u and v perpendicular to it), rad."""
    return float(math.atan2(np.dot(np.cross(u, v), about), np.dot(u, v)))


def _perpendicular(candidates, z: np.ndarray) -> np.ndarray:
    """The first candidate direction with a usable component perpendicular to z, made unit."""
    for c in candidates:
        v = c - np.dot(c, z) * z
        if np.linalg.norm(v) > 1e-6:
            return v / np.linalg.norm(v)
    raise AssertionError("unreachable: two of the candidates are perpendicular")


def _frame(x: np.ndarray, z: np.ndarray, origin: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = x, np.cross(z, x), z, origin
    return out


def dh_frames(chain: Chain) -> tuple[np.ndarray, list[tuple[float, float, float, float]]]:
    """(J+1, 4, 4) DH frames 0..J in the base link frame at q = 0 (mm), and (a mm, alpha, theta, d mm) per link."""
    zero = chain.zero_frames()
    axes = [(f[:3, 3], f[:3, :3] @ j.axis) for f, j in zip(zero, chain.joints)]  # (point, unit direction) per joint
    p1, z = axes[0]
    o = p1 - np.dot(p1, z) * z  # the point of axis 1 nearest the base link origin
    frames = [_frame(_perpendicular((np.eye(3)[0], np.eye(3)[1]), z), z, o)]
    table = []
    tip = zero[-1] @ chain.tip
    for i in range(len(axes)):
        prev = frames[-1]
        x0, z0, o0 = prev[:3, 0], prev[:3, 2], prev[:3, 3]
        if i + 1 < len(axes):
            p, w = axes[i + 1]
            c = np.cross(z0, w)
            s = float(np.linalg.norm(c))
            if s < PARALLEL_SIN:  # parallel: the common normal through o_{i-1}
                foot1, foot2 = o0, p + np.dot(o0 - p, w) * w
            else:
                r0, b = o0 - p, float(np.dot(z0, w))
                t = (b * np.dot(w, r0) - np.dot(z0, r0)) / (1 - b * b)
                u = (np.dot(w, r0) - b * np.dot(z0, r0)) / (1 - b * b)
                foot1, foot2 = o0 + t * z0, p + u * w
            r = foot2 - foot1
            length = float(np.linalg.norm(r))
            if length >= MEETS_MM:
                x = r / length
            else:
                x = c / s if s >= PARALLEL_SIN else x0
            x = x - np.dot(x, z0) * z0  # remove rounding: x_i is perpendicular to z_{i-1}
            x /= np.linalg.norm(x)
            frame = _frame(x, w, foot2)
        else:  # the last frame: on axis J at the foot of the tip origin, x from the tip link
            foot1 = o0 + np.dot(tip[:3, 3] - o0, z0) * z0
            x = _perpendicular((tip[:3, 0], tip[:3, 1], x0), z0)
            frame = _frame(x, z0, foot1)
        x1, z1, o1 = frame[:3, 0], frame[:3, 2], frame[:3, 3]
        d = float(np.dot(foot1 - o0, z0))
        a = float(np.dot(o1 - foot1, x1))
        a, d = (0.0 if abs(v) < SNAP_MM else v for v in (a, d))
        table.append((a, _angle(z0, z1, x1), _angle(x0, x1, z0), d))
        frames.append(frame)
    return np.array(frames), table


def chain_robot(chain: Chain, source: str = "") -> Robot:
    """The chain as a calsim Robot (module docstring): DH table, base, flange, ranges, names, masses."""
    frames, table = dh_frames(chain)
    zero = chain.zero_frames()
    joints = []
    for i, (joint, (a, alpha, theta, d)) in enumerate(zip(chain.joints, table)):
        mass = com = None
        if chain.masses is not None:
            kg, com_joint = chain.masses[i]
            # the lump is rigid in the joint's moved frame, which at q = 0 is zero[i]; DH frame i+1 is rigid there too
            com_base = zero[i][:3, :3] @ com_joint + zero[i][:3, 3]
            local = np.linalg.solve(frames[i + 1], np.append(com_base, 1.0))[:3]
            mass, com = float(kg), tuple(float(v) for v in local)
        joints.append(
            Joint(
                a_mm=a, alpha_rad=alpha, d_mm=d, theta_offset_rad=theta, min_rad=joint.lower, max_rad=joint.upper,
                sign=1, mass_kg=mass, com_mm=com, kind="prismatic" if joint.kind == "prismatic" else "revolute", name=joint.name,
            )
        )
    flange = np.linalg.solve(frames[-1], zero[-1] @ chain.tip)  # tip link in DH frame J
    base = frames[0]
    for m in (flange, base):  # rounding residue (~1e-10 mm) of zero offsets printed as zeros
        m[:3, 3] = np.where(np.abs(m[:3, 3]) < SNAP_MM, 0.0, m[:3, 3])
    robot = Robot(
        chain.robot_name, tuple(joints), (0.0, 0.0, 0.0), source or chain.robot_name,
        flange_rotation=tuple(tuple(float(v) for v in row) for row in flange[:3, :3]),
        base_frame=tuple(tuple(float(v) for v in row) for row in base[:3]),
        flange_translation_mm=tuple(float(v) for v in flange[:3, 3]),
        links=(chain.base_link, chain.tip_link),
    )
    robot = robot.with_tool((0.0, 0.0, 0.0), frame="flange")  # default target: the tip link's origin
    shown = source or chain.robot_name
    check_robot_ranges(robot, shown)  # each origin is in range; their sum along the chain must be too
    check_reach(robot, shown)
    return robot


def load_urdf_robot(path: str | Path, *, tip_link: str | None, base_link: str | None = None) -> Robot:
    """``--robot FILE.urdf --tip-link NAME [--base-link NAME]`` as a Robot (InputError on bad input)."""
    from .robot import robot_ref

    check_urdf_path(path)
    return chain_robot(read_chain(path, tip_link, base_link), source=robot_ref(str(path), tip_link, base_link))


def describe_chain(path: str | Path, tip_link: str | None, base_link: str | None = None) -> str:
    """Human-readable chain and derived DH description (``calsim robots --urdf``)."""
    chain = read_chain(path, tip_link, base_link)
    robot = chain_robot(chain, source=str(path))
    lines = [f"{chain.robot_name}: {chain.base_link} -> {chain.tip_link}, {len(chain.joints)} moving joints (fixed joints folded)", ""]
    lines.append(f"{'#':>2}  {'joint':<24} {'type':<10} {'axis (joint frame)':<22} range")
    for i, j in enumerate(chain.joints):
        unit, scale = ("mm", 1.0) if j.kind == "prismatic" else ("deg", 180.0 / math.pi)
        axis = " ".join(f"{v:+.3f}" for v in j.axis)
        lines.append(f"{i + 1:>2}  {j.name:<24} {j.kind:<10} {axis:<22} {j.lower * scale:.6g} .. {j.upper * scale:.6g} {unit}")
    lines += ["", "derived standard DH (q: deg for revolute, mm for prismatic joints; sign +1):",
              f"{'#':>2}  {'a_mm':>12} {'alpha_deg':>12} {'theta_off_deg':>14} {'d_mm':>12}  variable"]
    for i, j in enumerate(robot.joints):
        lines.append(
            f"{i + 1:>2}  {j.a_mm:12.6f} {math.degrees(j.alpha_rad):12.6f} {math.degrees(j.theta_offset_rad):14.6f} {j.d_mm:12.6f}  "
            + ("d" if j.kind == "prismatic" else "theta")
        )
    lines += ["", f"base: DH frame 0 in {chain.base_link} (R | t mm):"]
    lines += ["  " + " ".join(f"{v:+.9f}" for v in row[:3]) + f" | {row[3]:+.6f}" for row in robot.base_frame]
    lines += [f"flange: {chain.tip_link} in DH frame {robot.n_joints} (R | t mm):"]
    lines += ["  " + " ".join(f"{v:+.9f}" for v in robot.flange[r, :3]) + f" | {robot.flange[r, 3]:+.6f}" for r in range(3)]
    lines.append(f"masses: {'lumped per joint from the inertials' if robot.has_masses else 'none (no <inertial> in the file)'}")
    return "\n".join(lines)


__all__ = ["Chain", "UrdfJoint", "chain_robot", "describe_chain", "dh_frames", "load_urdf_robot", "read_chain"]
