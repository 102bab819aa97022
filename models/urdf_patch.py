"""The user's own URDF with a calibration applied: the input file, edited, never regenerated.

``--export-urdf`` on a URDF robot (``--robot FILE.urdf --tip-link NAME``) rewrites the input's XML
tree and keeps everything else of it: every link and joint with its name, meshes, inertials,
limits, transmissions, gazebo tags, comments and the text before ``<robot>`` (licence headers).
What changes:

- the ``<origin>`` of each moving joint of the measured chain (base link -> tip link);
- the ``<origin>`` of the first fixed joint after the last moving joint, when the chain has one
  (it carries the calibrated flange, so the tip link is the calibrated flange frame);
- added: link ``calsim_tcp`` (the measured point, tip link orientation), fixed joint
  ``calsim_tcp_joint`` from the tip link; and, when the base was estimated, link
  ``calsim_measurement`` (the measurement / tracker frame) hanging from the chain's base link by
  fixed joint ``calsim_measurement_joint``. The registration is where the instrument stood, not
  a property of the robot, so it is a leaf under the base link: the file's root and its tf tree
  (e.g. odom -> base_footprint on a mobile robot) stay as they were and the tree stays a tree.

The arithmetic (docs/design.md's world convention, models/calibrated.py): the calibrated frame
where joint i moves is G_i = F_{i-1} A_i (F the calibrated DH frames, A_i / B_i the parts of
link i before / after its motion, models/urdf.py), and the URDF's joint frame is tied to it by a
constant C_i = U_i^-1 G_i^0 (U_i the URDF joint frame at q = 0, G_i^0 the nominal frame; C_i's z
is the joint axis and its origin on the axis, so C_i^-1 M_i(q) C_i = Rz(q), or Tz(q) for a
slide). Hence, with Phi_i the fixed joints on the chain before joint i (kept):

    origin_1     = Phi_1^-1 · R^-1 B E(b) · A_1 · C_1^-1
    origin_{i+1} = Phi_{i+1}^-1 · C_i B_i E(p_i) A_{i+1} · C_{i+1}^-1
    tip          = C_J B_J E(p_J) F                     (the first fixed joint after joint J)

R the registration (arm.registration; identity when the base was not estimated), F the flange
(the tip link in DH frame J). An origin that comes out equal to the file's own to rounding
(1e-12 mm, 1e-14) keeps its text, so an uncalibrated arm gives back the input. dh, dh-hayati, joint-frames and offsets models are all exact this
way; a compliance or a lumped gravity sag is refused (models/urdf.py). Lengths in the file are
metres, angles rad, floats written with ``repr``.
"""

from __future__ import annotations

import io
import re
import xml.etree.ElementTree as ET

import numpy as np

from calsim.files.documents import read_bounded_text
from calsim.files.exceptions import InputError
from .calibrated import CalibratedArm
from .robot_refs import split_robot_ref
from .transforms import placement
from .urdf_chain import _read_joint, chain_robot, read_chain

MM = 1e-3  # metres per millimetre
TCP_LINK, TCP_JOINT = "calsim_tcp", "calsim_tcp_joint"
MEASUREMENT_LINK, MEASUREMENT_JOINT = "calsim_measurement", "calsim_measurement_joint"
SAME_MM, SAME_ROTATION = 1e-12, 1e-14  # below these a recomputed origin is the file's own (rounding: ~1e-14 mm, 3e-16)
_PROLOG_ITEM = re.compile(r"\s*(<\?.*?\?>|<!--.*?-->|<!DOCTYPE[^>]*>)", re.S)


def is_urdf_robot(arm: CalibratedArm) -> bool:
    """True when the arm's nominal robot is a URDF chain (its file is the one to patch)."""
    robot = arm.nominal
    return bool(robot.links[1]) and split_robot_ref(robot.source)[0].lower().endswith(".urdf")


def rpy(rot: np.ndarray) -> np.ndarray:
    """URDF roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a (3, 3) rotation, rad.

    Yaw and pitch come from the first column, roll from what is left (Rz Ry)^T R, so the angles
    give back R to rounding even at pitch = +-90 deg, where each of roll and yaw alone is
    ill-conditioned (a URDF's ``rpy="0 1.5708 0"`` is common)."""
    col = rot[:, 0]
    yaw = np.arctan2(col[1], col[0])
    pitch = np.arctan2(-col[2], np.hypot(col[0], col[1]))
    rest = (placement([0, 0, 0, 0, pitch, yaw])[:3, :3]).T @ rot  # Rx(roll) to rounding
    roll = np.arctan2(rest[2, 1], rest[1, 1])
    return np.array([roll, pitch, yaw])


def _set_origin(element: ET.Element, t: np.ndarray) -> None:
    """Write (4, 4) t (mm) as the element's <origin xyz rpy> (metres, rad), adding one if absent."""
    origin = element.find("origin")
    if origin is None:
        origin = ET.Element("origin")
        origin.tail = element.text
        element.insert(0, origin)
    origin.set("xyz", " ".join(repr(float(v)) for v in t[:3, 3] * MM))
    origin.set("rpy", " ".join(repr(float(v) + 0.0) for v in rpy(t[:3, :3])))  # + 0.0: no "-0.0"


def _split(robot, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from .urdf import _split_link  # one definition of A_i / B_i

    return _split_link(robot, row)


def patched_origins(arm: CalibratedArm, chain, after=None) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """({joint name: new origin (4, 4) mm}, tcp (3,) mm in the tip link frame) of ``arm`` on ``chain``.

    ``after``: the first fixed joint (urdf_chain.UrdfJoint) after the chain's last moving joint,
    which takes the calibrated flange; None when the tip link is the last moving joint's child."""
    robot = arm.nominal
    j = robot.n_joints
    nominal = np.zeros((1, j))
    from .world import World

    g0 = World(robot, np.zeros((j, 4)), np.zeros(6), np.zeros((j, 6))).frames(nominal)[0]  # nominal DH frames 0..J at q = 0
    zero = chain.zero_frames()
    c = [np.linalg.inv(zero[i]) @ g0[i] @ _split(robot, robot.dh[i])[0] for i in range(j)]
    parts = [_split(robot, row) for row in robot.dh + arm.dh_errors]
    places = placement(arm.placements)
    first = robot.base @ placement(arm.base) if robot.has_base else placement(arm.base)  # B E(b), measurement frame
    first = np.linalg.inv(placement(arm.registration)) @ first  # in the base link frame: B E(b_m)
    out = {}
    for i, joint in enumerate(chain.joints):
        before = first if i == 0 else c[i - 1] @ parts[i - 1][1] @ places[i - 1]
        fixed = chain.placements[i] @ np.linalg.inv(joint.origin)  # Phi_i
        out[joint.name] = np.linalg.inv(fixed) @ before @ parts[i][0] @ np.linalg.inv(c[i])
    tip = c[-1] @ parts[-1][1] @ places[-1] @ robot.flange  # the calibrated tip link in the last joint's moved frame
    tool = np.linalg.solve(robot.flange, np.append(robot.tool, 1.0))  # the target in the flange (tip link) frame
    if after is None:  # the tip link is the last joint's child: its frame stays, the TCP carries the correction
        return out, tip[:3] @ tool
    out[after.name] = tip @ np.linalg.inv(chain.tip) @ after.origin  # the rest of the fixed joints kept
    return out, tool[:3]


def _same(new: np.ndarray, old: np.ndarray) -> bool:
    """True when a recomputed origin (4, 4) mm is the file's own to rounding (an uncalibrated joint keeps its text)."""
    return bool(np.abs(new[:3, 3] - old[:3, 3]).max() < SAME_MM and np.abs(new[:3, :3] - old[:3, :3]).max() < SAME_ROTATION)


def _parse(text: str, source: str) -> tuple[ET.Element, str, str, dict[str, str]]:
    """(root, text before it, text after it, {prefix: uri} declared) of a URDF text."""
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True, insert_pis=True))
    try:
        parser.feed(text)
        root = parser.close()
        namespaces = dict(value for _, value in ET.iterparse(io.StringIO(text), events=("start-ns",)))
    except (ET.ParseError, RecursionError) as exc:
        raise InputError(f"{source}: not a URDF file (XML: {exc})") from None
    end = 0
    while (m := _PROLOG_ITEM.match(text, end)) is not None:
        end = m.end()
    start = text.index("<", end)
    close = text.rfind("</robot>")
    epilog = text[close + len("</robot>"):] if close >= 0 else "\n"
    return root, text[:start], epilog, namespaces


def _path_joints(root: ET.Element, base_link: str, tip_link: str) -> list[ET.Element]:
    by_child = {j.find("child").get("link"): j for j in root.findall("joint") if j.find("child") is not None}
    out, link = [], tip_link
    while link != base_link:
        out.append(by_child[link])
        link = out[-1].find("parent").get("link")
    return out[::-1]


def _drop_own(root: ET.Element, link: str, joint: str, chain_links: tuple[str, str], source: str) -> None:
    """Remove a previous export's ``link`` / ``joint`` (re-calibrating a patched file)."""
    if link in chain_links:
        raise InputError(f"{source}: link {link!r} is calsim's own (an earlier export); choose the robot's own --tip-link / --base-link")
    for element in list(root):
        if (element.tag == "link" and element.get("name") == link) or (element.tag == "joint" and element.get("name") == joint):
            root.remove(element)
    if any(j.find("parent") is not None and j.find("parent").get("link") == link for j in root.findall("joint")):
        raise InputError(f"{source}: link {link!r} (calsim's own name) has children; rename it before exporting")


def _append(root: ET.Element, link: str, joint: str, parent: str, t: np.ndarray, comment: str) -> None:
    indent = "\n  "
    last = root[-1] if len(root) else None
    if last is not None:
        last.tail = indent
    elements = [_comment(comment), ET.Element("link", name=link), ET.Element("joint", name=joint, type="fixed")]
    body = elements[2]
    for tag, value in (("parent", parent), ("child", link)):
        ET.SubElement(body, tag, link=value).tail = "\n    "
    body.text = "\n    "
    _set_origin(body, t)
    body[-1].tail = "\n  "
    for k, element in enumerate(elements):
        element.tail = indent if k < len(elements) - 1 else "\n"
        root.append(element)


def patched_urdf(arm: CalibratedArm) -> str:
    """The input URDF of ``arm``'s nominal robot with the calibration applied (module docstring)."""
    from .urdf import check_expressible

    check_expressible(arm)
    robot = arm.nominal
    path = split_robot_ref(robot.source)[0]
    base_link, tip_link = robot.links
    source = str(path)
    text = read_bounded_text(path, "URDF file", missing=f"{source}: the URDF the calibration was made on is not there any more; --export-urdf patches that file")
    chain = read_chain(path, tip_link, base_link)
    again = chain_robot(chain)
    if not (np.array_equal(again.dh, robot.dh) and np.array_equal(again.base, robot.base) and np.array_equal(again.flange, robot.flange)):
        raise InputError(f"{source}: the chain {base_link} -> {tip_link} is not the one calibrated (the file changed since?)")
    root, prolog, epilog, namespaces = _parse(text, source)
    path_joints = _path_joints(root, base_link, tip_link)
    moving = {j.name for j in chain.joints}
    last = max(k for k, e in enumerate(path_joints) if e.get("name") in moving)
    after = next((_read_joint(e, source) for e in path_joints[last + 1:] if e.get("type") == "fixed"), None)
    origins, tcp = patched_origins(arm, chain, after)
    changed = []
    for element in path_joints:
        name = element.get("name")
        if name in origins and not _same(origins[name], _read_joint(element, source).origin):
            _set_origin(element, origins[name])
            changed.append(name)
    _drop_own(root, TCP_LINK, TCP_JOINT, robot.links, source)
    _drop_own(root, MEASUREMENT_LINK, MEASUREMENT_JOINT, robot.links, source)
    tcp_t = np.eye(4)
    tcp_t[:3, 3] = tcp
    _append(root, TCP_LINK, TCP_JOINT, tip_link, tcp_t, f" calsim ({arm.model}): the calibrated measured point, in {tip_link} ")
    if arm.registration.any():
        _append(root, MEASUREMENT_LINK, MEASUREMENT_JOINT, base_link, np.linalg.inv(placement(arm.registration)),
                " calsim: the measurement (tracker) frame the calibration was estimated in, in the base link ")
    for prefix, uri in namespaces.items():  # declarations ElementTree would drop when no element uses them
        if prefix and not any(k == f"xmlns:{prefix}" for k in root.attrib):
            root.set(f"xmlns:{prefix}", uri)
    note = (f" calibrated by calsim ({arm.model}): origins of the joints {', '.join(changed) or '(none)'} changed; "
            f"added {TCP_LINK}" + (f" and {MEASUREMENT_LINK}" if arm.registration.any() else "") + " ")
    comment = _comment(note)
    comment.tail = root.text
    root.insert(0, comment)
    return prolog + _unspaced(ET.tostring(root, encoding="unicode")) + epilog


def _comment(text: str) -> ET.Element:
    """An XML comment of ``text`` (which may hold the user's link names): no "--" inside, none at the end."""
    while "--" in text:
        text = text.replace("--", "- -")
    return ET.Comment(text if not text.endswith("-") else text + " ")


def _unspaced(xml: str) -> str:
    """ElementTree's ``<tag />`` written ``<tag/>`` as URDF files (and xacro) write them, so a diff
    against the input shows the origins only; comments are left as they are."""
    parts = re.split(r"(<!--.*?-->)", xml, flags=re.S)
    return "".join(part if part.startswith("<!--") else part.replace(" />", "/>") for part in parts)


__all__ = ["MEASUREMENT_JOINT", "MEASUREMENT_LINK", "TCP_JOINT", "TCP_LINK", "is_urdf_robot", "patched_origins", "patched_urdf", "rpy"]
