"""An independent position model of the IPA UR10 campaign for the tests: numpy DH + scipy least squares.

Written from the data README's standard DH table of the UR10 (CB3), not from calsim's kinematics:
p = R_base FK(q) p_tool + t_base, all in mm; the registration (base 6, tool 3) is solved by
``scipy.optimize.least_squares`` from a Kabsch start. Used by tests/test_ur10_data.py and tests/test_register_ur10.py.

The richer model (``full_model``) adds to the DH errors a gravity-torque compliance of joints 2-4
and harmonic joint errors, both as changes of the joint angles before the DH chain. The gravity
torques come from the URDF's link masses and centres of mass (its ``<inertial>`` tags, read here
with ElementTree and chained with numpy, not with calsim's URDF reader), the arm standing upright
(gravity along -z of ``base_link``), no payload.
"""

from __future__ import annotations

import numpy as np
from xml.etree import ElementTree

from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

A_MM = np.array([0.0, -612.0, -572.3, 0.0, 0.0, 0.0])
D_MM = np.array([127.3, 0.0, 0.0, 163.941, 115.7, 92.2])
ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])


def flange(q: np.ndarray, da=0.0, dd=0.0, dalpha=0.0, dtheta=0.0) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3, 3) rotations and (N, 3) positions (mm) of the DH flange for joint angles q (N, 6) rad."""
    n = len(q)
    rot, pos = np.broadcast_to(np.eye(3), (n, 3, 3)).copy(), np.zeros((n, 3))
    a, d, al = A_MM + da, D_MM + dd, ALPHA + dalpha
    for j in range(6):
        th = q[:, j] + (dtheta[j] if np.ndim(dtheta) else dtheta)
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al[j]), np.sin(al[j])
        link = np.zeros((n, 3, 3))
        link[:, 0, 0], link[:, 0, 1], link[:, 0, 2] = ct, -st * ca, st * sa
        link[:, 1, 0], link[:, 1, 1], link[:, 1, 2] = st, ct * ca, -ct * sa
        link[:, 2, 1], link[:, 2, 2] = sa, ca
        offset = np.stack([a[j] * ct, a[j] * st, np.full(n, d[j])], axis=1)
        pos = pos + np.einsum("nij,nj->ni", rot, offset)
        rot = rot @ link
    return rot, pos


DH_KEYS = ("da", "dd", "dalpha", "dtheta")


def _predict(x, q, geometry=None):
    geometry = geometry or {}
    rot, pos = flange(joint_angles(q, geometry), **{k: v for k, v in geometry.items() if k in DH_KEYS})
    base = Rotation.from_rotvec(x[:3])
    return base.apply(np.einsum("nij,j->ni", rot, x[6:9]) + pos) + x[3:6]


def register(q: np.ndarray, points: np.ndarray, geometry=None) -> tuple[np.ndarray, float]:
    """Base (rotation vector rad, translation mm) and tool (mm, flange frame) by least squares, and the fit's RMS (mm).

    q (N, 6) rad, points (N, 3) mm in the tracker frame."""
    geometry = geometry or {}
    _, pos = flange(joint_angles(q, geometry), **{k: v for k, v in geometry.items() if k in DH_KEYS})
    pc, mc = pos.mean(0), points.mean(0)
    u, _, vt = np.linalg.svd((points - mc).T @ (pos - pc))
    r = u @ np.diag([1, 1, np.linalg.det(u @ vt)]) @ vt  # Kabsch: points ~ r pos + t
    x0 = np.concatenate([Rotation.from_matrix(r).as_rotvec(), mc - r @ pc, [0.0, 0.0, 100.0]])
    fit = least_squares(lambda x: (_predict(x, q, geometry) - points).ravel(), x0, method="lm", xtol=1e-12, ftol=1e-12)
    errors = np.linalg.norm(_predict(fit.x, q, geometry) - points, axis=1)
    return fit.x, float(np.sqrt(np.mean(errors**2)))


# Held at nominal in the full fit, each explained by another parameter (so the least squares are well posed):
# d1 by the base height, theta1 by the base's turn about z, d3 and d4 by d2 (joints 2-4 are parallel),
# d5, theta5 and the whole last link by the tool point (a point, not a frame, is measured).
FIXED = {"dd": (0, 2, 3, 4, 5), "dtheta": (0, 4, 5), "da": (5,), "dalpha": (5,)}
FREE = {name: [j for j in range(6) if j not in FIXED.get(name, ())] for name in ("da", "dd", "dalpha", "dtheta")}


def full_dh(q: np.ndarray, points: np.ndarray) -> tuple[dict, np.ndarray]:
    """The DH errors (but FIXED) with base and tool, least squares from the registration: (geometry errors, registration x)."""
    x_reg, _ = register(q, points)
    sizes = [len(FREE[n]) for n in FREE]

    def unpack(x):
        geometry, k = {}, 0
        for name, size in zip(FREE, sizes):
            geometry[name] = np.zeros(6)
            geometry[name][FREE[name]] = x[k: k + size]
            k += size
        return geometry, x[k:]

    def residual(x):
        geometry, reg = unpack(x)
        return (_predict(reg, q, geometry) - points).ravel()

    fit = least_squares(residual, np.concatenate([np.zeros(sum(sizes)), x_reg]), method="lm", xtol=1e-12, ftol=1e-12)
    return unpack(fit.x)


def rms(q, points, geometry, reg) -> float:
    """Position RMS (mm) of a fitted model on poses q (N, 6) rad and points (N, 3) mm."""
    return float(np.sqrt(np.mean(np.sum((_predict(reg, q, geometry) - points) ** 2, axis=1))))


def _urdf_chain(urdf) -> list[dict]:
    """The revolute joints from base_link to wrist_3_link: origin (xyz m, rpy rad), axis, and the child link's mass (kg) and
    centre of mass (m, child frame)."""
    root = ElementTree.parse(urdf).getroot()
    links = {link.get("name"): link for link in root.findall("link")}
    # the revolute joints by parent link (not the <transmission> joints, nor the fixed ones such as base_link-base)
    joints = {joint.find("parent").get("link"): joint for joint in root.findall("joint") if joint.get("type") == "revolute"}
    chain, link = [], "base_link"
    while link in joints:
        joint = joints[link]
        link = joint.find("child").get("link")
        origin, inertial = joint.find("origin"), links[link].find("inertial")
        chain.append({
            "xyz": np.array([float(v) for v in origin.get("xyz").split()]),
            "rpy": np.array([float(v) for v in origin.get("rpy").split()]),
            "axis": np.array([float(v) for v in joint.find("axis").get("xyz").split()]),
            "mass": float(inertial.find("mass").get("value")),
            "com": np.array([float(v) for v in inertial.find("origin").get("xyz").split()]),
        })
    return chain


def gravity_torques(q: np.ndarray, urdf) -> np.ndarray:
    """(N, 6) gravity torques (N m) about each joint axis at joint angles q (N, 6) rad, from the URDF's masses; g = 9.81 m/s^2
    along -z of base_link."""
    chain = _urdf_chain(urdf)
    n = len(q)
    rot, pos = np.broadcast_to(np.eye(3), (n, 3, 3)).copy(), np.zeros((n, 3))
    origins, axes, coms, weights = [], [], [], []
    for j, joint in enumerate(chain):
        pos = pos + rot @ joint["xyz"]
        rot = rot @ Rotation.from_euler("xyz", joint["rpy"]).as_matrix()  # URDF rpy: fixed-axis roll, pitch, yaw
        origins.append(pos)
        axes.append(rot @ joint["axis"])
        rot = rot @ Rotation.from_rotvec(np.outer(q[:, j], joint["axis"])).as_matrix()
        coms.append(pos + rot @ joint["com"])
        weights.append(joint["mass"] * np.array([0.0, 0.0, -9.81]))
    torques = np.zeros((n, len(chain)))
    for j in range(len(chain)):
        moment = sum(np.cross(coms[k] - origins[j], weights[k]) for k in range(j, len(chain)))
        torques[:, j] = np.sum(axes[j] * moment, axis=1)
    return torques


def joint_angles(q: np.ndarray, geometry: dict) -> np.ndarray:
    """q (N, 6) rad with the geometry's joint-angle errors added: ``compliance`` (rad per N m) times ``torques`` (N, 6) N m,
    and ``harmonics`` (6, 4) rad: a sin q + b cos q + c sin 2q + d cos 2q per joint."""
    out = q
    if "compliance" in geometry:
        out = out + geometry["compliance"] * geometry["torques"]
    if "harmonics" in geometry:
        h = geometry["harmonics"]
        out = out + h[:, 0] * np.sin(q) + h[:, 1] * np.cos(q) + h[:, 2] * np.sin(2 * q) + h[:, 3] * np.cos(2 * q)
    return out


COMPLIANT = (1, 2, 3)  # joints 2-4 (shoulder lift, elbow, wrist 1), 0-based
# Joints 1-5. The measured point lies near the flange axis, so joint 6's rotation hardly moves it: its harmonics are not
# determined by positions (left free they wander to radians), as dtheta6 is held above.
HARMONIC = (0, 1, 2, 3, 4)


def full_model(q: np.ndarray, points: np.ndarray, torques: np.ndarray, *, compliant=COMPLIANT, harmonic=HARMONIC) -> tuple[dict, np.ndarray, object]:
    """Full DH (but FIXED) + a compliance of joints 2-4 under ``torques`` (N, 6) N m + harmonics of joints 1-5, with base
    and tool, by least squares from the registration: (geometry, registration x, scipy's result). The geometry keeps
    ``torques`` for these poses; replace it (``dict(geometry, torques=...)``) to predict others. ``compliant``, ``harmonic``:
    other joint sets (0-based; empty drops the term)."""
    x_reg, _ = register(q, points)
    sizes = [len(FREE[n]) for n in FREE]
    n_dh = sum(sizes)
    # Scale the unknowns so that LM's steps are balanced: compliance ~ 1e-6 rad/(N m), harmonics ~ 1e-4 rad.
    scale = np.concatenate([np.ones(n_dh), np.full(len(compliant), 1e-6), np.full(4 * len(harmonic), 1e-4)])

    def unpack(z):
        x = z[: len(scale)] * scale
        geometry, k = {}, 0
        for name, size in zip(FREE, sizes):
            geometry[name] = np.zeros(6)
            geometry[name][FREE[name]] = x[k: k + size]
            k += size
        geometry["compliance"] = np.zeros(6)
        geometry["compliance"][list(compliant)] = x[k: k + len(compliant)]
        geometry["harmonics"] = np.zeros((6, 4))
        geometry["harmonics"][list(harmonic)] = x[k + len(compliant):].reshape(len(harmonic), 4)
        geometry["torques"] = torques
        return geometry, z[len(scale):]

    def residual(z):
        geometry, reg = unpack(z)
        return (_predict(reg, q, geometry) - points).ravel()

    fit = least_squares(residual, np.concatenate([np.zeros(len(scale)), x_reg]), method="lm", xtol=1e-12, ftol=1e-12)
    geometry, reg = unpack(fit.x)
    return geometry, reg, fit
