"""The calibrated arm (models/calibrated.py) as MJCF that measures like the calibration.

The geometry is ``mjcf.build_spec`` of the arm's World (base, DH errors, placements: exact,
docs/world.md), named after the calibration. ``spec.to_xml()`` keeps about six significant
digits (docs/design.md), so every body / joint / site placement (and joint ranges, stiffnesses and
the assumed masses) is rewritten afterwards with ``repr`` floats: the file's kinematics equal the calibration's to rounding (tests: 1e-9 mm).

A compliance (model +compliance) becomes what MuJoCo can express: joint ``stiffness`` k_i = 1e6 /
c_i N m/rad on the joints with c_i > 0 (joints with c_i = 0 carry no spring: rigid, held by
their servo), the assumed masses the gravity torques were identified with (link i's mass at its
centre of mass, the payload on the flange), and ``option gravity`` along the robot base frame's
-z in the measurement frame. Set ``qpos_spring`` to the commanded angles and MuJoCo's static
equilibrium is the sagged arm. That equilibrium is the exact one, k (q - q_cmd) + g(q) = 0 with
g on the calibrated geometry, where the calibration uses its first-order form with g on the
nominal geometry (optim/idmodels/compliance.py): the two agree to second order in the sag
(measured in the tests; docs/workflow.md).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from .calibrated import C_UNIT, CalibratedArm
from calsim.files.escapes import xml_chars
from calsim.files.exceptions import InputError
from .masses import GRAVITY
from .mjcf import MM, build_spec, link_name
from .transforms import placement

PAYLOAD_BODY = "payload"


def arm_spec(arm: CalibratedArm) -> mujoco.MjSpec:
    """MjSpec of the calibrated arm in the measurement frame, compliance included (module docstring).

    A +gravity model's lumped sag (no stiffness and masses behind it) is refused: it is in calibrated.toml."""
    if arm.has_lumped_gravity:
        raise InputError(f"MJCF cannot express the lumped gravity sag of model {arm.model!r} (no stiffness and masses behind it); it is in calibrated.toml")
    if arm.has_harmonics or arm.has_thermal:
        raise InputError(f"MJCF cannot express the joint harmonic or thermal terms of model {arm.model!r}; they are in calibrated.toml")
    spec = build_spec(arm.world())
    spec.modelname = xml_chars(arm.name)  # as models/mjcf.py: MuJoCo escapes <, &, " itself, not control characters
    if arm.compliance_urad_per_nm is None:
        return spec
    spec.option.gravity = GRAVITY * np.asarray(arm.gravity, float)
    masses = arm.masses
    for i in range(arm.n_joints):
        body = spec.body(link_name(i + 1))
        body.mass = float(masses.link_mass_kg[i])
        inv = np.linalg.inv(placement(arm.placements[i]))  # com is in DH frame i; the body frame is DH frame i · E(p_i)
        body.ipos = (inv[:3, :3] @ np.asarray(masses.link_com_mm[i], float) + inv[:3, 3]) * MM
        c = arm.compliance_urad_per_nm[i]
        if c > 0:
            spec.joint(f"q{i + 1}").stiffness = [1.0 / (c * C_UNIT), 0.0, 0.0]  # mujoco 4: (linear, higher-order terms)
    if masses.payload_kg > 0:
        inv = np.linalg.inv(placement(arm.placements[-1]))
        payload = spec.body(link_name(arm.n_joints)).add_body(name=PAYLOAD_BODY, pos=[0.0, 0.0, 0.0])
        payload.explicitinertial = True
        payload.mass = float(masses.payload_kg)
        payload.ipos = (inv[:3, :3] @ np.asarray(masses.payload_com_mm, float) + inv[:3, 3]) * MM
        payload.inertia = [1e-6, 1e-6, 1e-6]  # statics only
    return spec


def _text(values) -> str:
    return " ".join(repr(float(v)) for v in np.asarray(values, float).reshape(-1))


def full_precision_xml(spec: mujoco.MjSpec) -> str:
    """``spec.to_xml()`` with every named body's pos / quat (and its inertial's pos / mass), joint's pos /
    axis (and range / stiffness where written) and site's pos in ``repr`` floats."""
    root = ET.fromstring(spec.to_xml())
    fields = {"body": ("pos", "quat"), "joint": ("pos", "axis"), "site": ("pos",)}
    optional = {"joint": ("range", "stiffness")}  # only where to_xml wrote them (a slide's range in m, a spring)
    lookup = {"body": spec.body, "joint": spec.joint, "site": spec.site}
    for tag, attributes in fields.items():
        for element in root.iter(tag):
            name = element.get("name")
            item = lookup[tag](name) if name else None
            if item is None:
                continue
            for attribute in attributes:
                element.set(attribute, _text(getattr(item, attribute)))
            for attribute in optional.get(tag, ()):
                if element.get(attribute) is not None:
                    element.set(attribute, _text(getattr(item, attribute)))
            inertial = element.find("inertial") if tag == "body" else None
            if inertial is not None:  # the assumed masses of a compliance, as identified
                inertial.set("pos", _text(item.ipos))
                inertial.set("mass", _text(item.mass))
    return ET.tostring(root, encoding="unicode") + "\n"


def arm_xml(arm: CalibratedArm) -> str:
    """The MJCF text of ``arm`` at full precision."""
    return full_precision_xml(arm_spec(arm))
