"""Checks of a URDF file before its chain is walked (models/urdf_chain.py reads and walks it).

What is given as the URDF must be a regular file (a folder, device, FIFO or socket is named as
such, found by ``os.stat`` alone, so nothing blocks or streams); the joints must form a tree
(declared links, unique names, one parent per link, no loop), so that any walk from a link
towards the root ends within as many steps as there are links. User text echoed in a message
is shortened (``short``).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import TYPE_CHECKING

from calsim.files.exceptions import InputError

if TYPE_CHECKING:
    from .urdf_chain import UrdfJoint

MAX_ELEMENTS = 5000  # <link> or <joint> elements in one file: whole cells of robots have a few hundred


def short(text: str, limit: int = 80) -> str:
    """User text as echoed in a message: at most ``limit`` characters."""
    return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"


def names_list(names, limit: int = 12) -> str:
    names = [short(str(n), 40) for n in names]
    return ", ".join(names[:limit]) + (f", ... ({len(names)} in all)" if len(names) > limit else "")


def check_urdf_path(path: str | Path, what: str = "URDF file") -> None:
    """InputError unless ``path`` is a regular file (after symlinks), saying what it is instead.

    ``os.stat`` only: nothing is opened, so a FIFO never blocks and a device is never read."""
    shown = short(str(path))
    try:
        st = os.stat(path)
    except FileNotFoundError:
        dangling = os.path.islink(path)
        raise InputError(f"no such {what} {shown!r}" + (" (a symbolic link to nothing)" if dangling else "")) from None
    except OSError as exc:
        raise InputError(f"cannot read the {what} {shown!r}: {exc.strerror or exc}") from None
    if stat.S_ISREG(st.st_mode):
        return
    kinds = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
             (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))
    kind = next((name for test, name in kinds if test(st.st_mode)), "not a regular file")
    via = f" (a symbolic link to {short(os.path.realpath(path))})" if os.path.islink(path) else ""
    raise InputError(f"the {what} {shown!r}{via} is {kind}, not a file")


def link_names(root, source: str) -> dict:
    """{name: <link> element}, after the element counts are checked (MAX_ELEMENTS) and the names found unique."""
    for tag in ("link", "joint"):
        count = sum(1 for _ in root.iterfind(tag))
        if count > MAX_ELEMENTS:
            raise InputError(f"{source}: {count} <{tag}> elements, more than the {MAX_ELEMENTS} calsim reads from one URDF")
    links: dict = {}
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            raise InputError(f"{source}: a <link> has no name")
        if name in links:
            raise InputError(f"{source}: two links are named {short(name, 40)!r}; URDF link names are unique")
        links[name] = link
    return links


def check_tree(links: dict, joints: list[UrdfJoint], source: str) -> dict[str, UrdfJoint]:
    """The joint above each link (by child link name), once the joints are known to form a forest:
    every joint joins declared links, no link has two parent joints, and no chain of parents loops."""
    names: set[str] = set()
    by_child: dict[str, UrdfJoint] = {}
    for joint in joints:
        if joint.name in names:
            raise InputError(f"{source}: two joints are named {short(joint.name, 40)!r}; URDF joint names are unique")
        names.add(joint.name)
        for end in (joint.parent, joint.child):
            if end not in links:
                raise InputError(f"{source}: joint {short(joint.name, 40)!r} names link {short(end, 40)!r}, which has no <link> element")
        if joint.child in by_child:
            raise InputError(
                f"{source}: link {short(joint.child, 40)!r} has two parents (joints {short(by_child[joint.child].name, 40)!r} "
                f"and {short(joint.name, 40)!r}); a URDF is a tree"
            )
        by_child[joint.child] = joint
    done: set[str] = set()  # links known to lead up to a root
    for start in links:
        walk, seen, link = [], set(), start
        while link in by_child and link not in done:
            if link in seen:  # each link has one parent, so a repeat is a loop; at most len(links) steps
                loop = walk[walk.index(link):]
                raise InputError(
                    f"{source}: the joints form a kinematic loop ({' -> '.join(short(n, 40) for n in loop[:6])}"
                    f"{' ...' if len(loop) > 6 else ''} -> {short(link, 40)}); calsim reads serial chains of a tree"
                )
            seen.add(link)
            walk.append(link)
            link = by_child[link].parent
        done.update(walk)
    return by_child


def is_above(by_child: dict[str, UrdfJoint], upper: str, lower: str) -> bool:
    """Whether link ``upper`` is an ancestor of link ``lower`` (the tree is checked: the walk ends)."""
    link = lower
    while link in by_child:
        link = by_child[link].parent
        if link == upper:
            return True
    return False
