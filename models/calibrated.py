"""The calibrated robot: every identification model's result as one arm, and its robot TOML.

A calibration of any model (dh, dh-hayati, joint-frames, each optionally +compliance, with the
base / tool frames estimated or not) is written in the world's convention (models/world.py,
docs/world.md):

    target(q) = B · E(b) · prod_i [ DH_i(nominal_i + ddh_i, q_link_i) · E(p_i) ] · [tool; 1]
    q_link = q - c ⊙ g(q)        (+compliance only; g from the *nominal* geometry and the assumed masses)
    q_link = q - 1e-6 Phi(q) theta   (+gravity instead: lumped terms, Phi of optim/idmodels/gravity.py; TOML only)
    q_link += h_a sin q + h_b cos q + h_c sin 2q + h_d cos 2q   (+harmonics, per joint, rad; TOML only)
    target(q, T) = o + (1 + alpha (T - T0)) (target(q) - o)      (+thermal, alpha 1/K; TOML only; at T0 by default)

o: the point the arm expands about, the nominal base's origin placed by the registration R.

B: the robot's nominal base (``Robot.base``: DH frame 0 in the robot base frame, a URDF chain's
base link; the identity for DH files without [base]); b: the placement of DH frame 0, B · E(b) in
the measurement frame (the estimated base block R composed with the model's own base error b_m:
B E(b) = R B E(b_m)); p_i: per-frame placements (Hayati's beta is p_i = (0, 0, 0, 0, beta, 0),
joint-frames' p_i are its own); c: compliance, urad per N m (prismatic joints are rigid, 0).
A prismatic joint's q is mm; the tool is in DH frame J (``Robot.tool``, flange placement applied). ``CalibratedArm`` holds these
terms and evaluates them; its positions are the calibration's predictions exactly.

Robot TOML (docs/workflow.md "from measurements to an accurate robot"): the ``[[joint]]`` rows are
the calibrated DH table (nominal + ddh), so any DH reader gets the DH part; what a DH table cannot
hold goes in an optional ``[calibration]`` table, written only when needed:

    [calibration]
    model = "joint-frames+compliance"          # what was identified (information)
    dh_errors = [[da_mm, dalpha_deg, dtheta_deg, dd_mm], ...]   # already in the rows; rows - these = nominal
    base_placement = [x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg] # E(b)
    registration = [x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg]   # R: the robot base frame in the measurement frame (part of b)
    gravity = [gx, gy, gz]                     # unit direction of gravity in the measurement frame
    frame_placements = [[x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg], ...]   # E(p_i), one per joint
    compliance_urad_per_nm = [c_1, ..., c_J]   # 0: rigid
    link_mass_kg = [...]; link_com_mm = [[...], ...]; payload_kg = ...; payload_com_mm = [...]
    gravity_terms_urad = [...]                 # +gravity: lumped theta, q_link = q - 1e-6 Phi(q) theta (optim/idmodels/gravity.py)
    harmonics_rad = [[a, b, c, d], ...]        # +harmonics: one row per joint (optim/idmodels/harmonics.py)
    thermal_alpha_per_k = ...; reference_temperature_c = ...   # +thermal (optim/idmodels/thermal.py)
    not_determined = ["dd3", ...]              # directions the data did not determine (held at nominal)

Numbers are ``repr`` floats, so a file reads back to the same arm to rounding (1e-12 mm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from calsim.files.escapes import toml_comment, toml_string
from calsim.files.exceptions import InputError
from .robot import Robot

C_UNIT = 1e-6  # rad / (N m) per compliance unit (urad per N m), as optim/idmodels/compliance.py
_BLOCK_KEYS = (
    "model", "dh_errors", "base_placement", "registration", "gravity", "frame_placements", "compliance_urad_per_nm",
    "link_mass_kg", "link_com_mm", "payload_kg", "payload_com_mm", "not_determined", "gravity_terms_urad",
    "harmonics_rad", "thermal_alpha_per_k", "reference_temperature_c",
)


@dataclass(frozen=True, eq=False)
class CalibratedArm:
    """The identified arm in the world's convention (module docstring); lengths mm, angles rad."""

    nominal: Robot  # the identifier's nominal robot, its tool the calibrated target (DH frame J)
    dh_errors: np.ndarray  # (J, 4) da mm, dalpha rad, dtheta rad, dd mm
    base: np.ndarray = None  # (6,) b: B E(b) is DH frame 0 in the measurement frame
    placements: np.ndarray = None  # (J, 6) E(p_i)
    compliance_urad_per_nm: np.ndarray | None = None  # (J,) c, or None: rigid
    masses: object | None = None  # models.masses.MassModel the compliance's g uses
    model: str = "dh"
    not_determined: tuple[str, ...] = ()
    name: str = ""
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))  # g direction in the measurement frame (masses.py)
    registration: np.ndarray = None  # (6,) R: the robot base frame in the measurement frame (the --estimate base block); part of ``base``
    gravity_terms_urad: np.ndarray | None = None  # (4J(J+1)/2,) a +gravity model's lumped theta (optim/idmodels/gravity.py), or None
    harmonics_rad: np.ndarray | None = None  # (J, 4) a +harmonics model's a, b, c, d per joint, rad (optim/idmodels/harmonics.py), or None
    thermal_alpha_per_k: float | None = None  # a +thermal model's alpha, 1/K (optim/idmodels/thermal.py), or None
    reference_temperature_c: float | None = None  # its T0, deg C: the identification campaign's mean

    def __post_init__(self):
        j = self.nominal.n_joints
        set_ = object.__setattr__
        set_(self, "dh_errors", _array(self.dh_errors, (j, 4), "dh_errors"))
        set_(self, "base", _array(np.zeros(6) if self.base is None else self.base, (6,), "base"))
        set_(self, "placements", _array(np.zeros((j, 6)) if self.placements is None else self.placements, (j, 6), "placements"))
        set_(self, "registration", _array(np.zeros(6) if self.registration is None else self.registration, (6,), "registration"))
        if self.gravity_terms_urad is not None:
            set_(self, "gravity_terms_urad", _array(self.gravity_terms_urad, (2 * j * (j + 1),), "gravity_terms_urad"))
        if self.harmonics_rad is not None:
            set_(self, "harmonics_rad", _array(self.harmonics_rad, (j, 4), "harmonics_rad"))
        if (self.thermal_alpha_per_k is None) != (self.reference_temperature_c is None):
            raise InputError("calibrated arm: a thermal expansion needs both alpha and its reference temperature")
        if self.thermal_alpha_per_k is not None:
            set_(self, "thermal_alpha_per_k", float(_numbers(self.thermal_alpha_per_k, (), "calibrated arm: thermal_alpha_per_k")))
            set_(self, "reference_temperature_c", float(_numbers(self.reference_temperature_c, (), "calibrated arm: reference_temperature_c")))
        if self.compliance_urad_per_nm is not None:
            set_(self, "compliance_urad_per_nm", _array(self.compliance_urad_per_nm, (j,), "compliance"))
            if self.masses is None:
                raise InputError("a compliance needs the mass model its gravity torques were computed with")
        if not self.name:
            set_(self, "name", f"{self.nominal.name}-calibrated")

    @property
    def n_joints(self) -> int:
        return self.nominal.n_joints

    @property
    def has_compliance(self) -> bool:
        return self.compliance_urad_per_nm is not None and bool(np.any(self.compliance_urad_per_nm))

    @property
    def has_lumped_gravity(self) -> bool:
        """True for a +gravity model's sag q - 1e-6 Phi(q) theta (no mass model: TOML only)."""
        return self.gravity_terms_urad is not None and bool(np.any(self.gravity_terms_urad))

    @property
    def has_harmonics(self) -> bool:
        return self.harmonics_rad is not None and bool(np.any(self.harmonics_rad))

    @property
    def has_thermal(self) -> bool:
        return self.thermal_alpha_per_k is not None

    @property
    def is_dh_table(self) -> bool:
        """True when the arm is exactly its calibrated DH table (no base, placements, sag, harmonic or thermal term)."""
        return not (self.base.any() or self.placements.any() or self.has_compliance or self.has_lumped_gravity or self.has_harmonics or self.has_thermal)

    def world(self):
        """The geometric arm as a models.world.World (no compliance)."""
        from .world import World

        return World(self.nominal, self.dh_errors, self.base, self.placements)

    def rigid(self) -> CalibratedArm:
        """The same geometry without the joint terms (compliance or lumped sag, harmonics) and the thermal term."""
        return replace(self, compliance_urad_per_nm=None, gravity_terms_urad=None, harmonics_rad=None, thermal_alpha_per_k=None,
                       reference_temperature_c=None, model=self.model.split("+")[0])

    def link_angles(self, q_rad) -> np.ndarray:
        """(N, J) link-side angles q - c ⊙ g(q) (or the lumped sag) + the harmonic error h(q), rad (q itself for a rigid arm)."""
        q = np.atleast_2d(np.asarray(q_rad, dtype=float))
        if not self.has_harmonics:
            return self._sagged(q)
        h = self.harmonics_rad  # every term at the recorded q, as the identification models (optim/idmodels/chain.py)
        return self._sagged(q) + h[:, 0] * np.sin(q) + h[:, 1] * np.cos(q) + h[:, 2] * np.sin(2 * q) + h[:, 3] * np.cos(2 * q)

    def _sagged(self, q) -> np.ndarray:
        if self.has_lumped_gravity:  # the +gravity model's sag, on the nominal geometry
            from .lumped_gravity import G_UNIT, gravity_regressor

            return q - G_UNIT * gravity_regressor(self.nominal, q) @ self.gravity_terms_urad
        if not self.has_compliance:
            return q
        from .masses import gravity_torque

        return q - C_UNIT * self.compliance_urad_per_nm * gravity_torque(self.nominal, self.masses, q)

    def frames(self, q_rad, temperature_c=None) -> np.ndarray:
        """(N, J+1, 4, 4) frames 0..J in the measurement frame, mm (J: the flange, DH frame J · E(p_J)).

        ``temperature_c`` (N,) deg C: a +thermal arm at those temperatures (default its T0)."""
        f = self.world().frames(self.link_angles(q_rad))
        if self.has_thermal and temperature_c is not None:
            o = self.thermal_origin
            s = 1.0 + self.thermal_alpha_per_k * (np.asarray(temperature_c, float) - self.reference_temperature_c)
            f[..., :3, 3] = o + s[:, None, None] * (f[..., :3, 3] - o)
        return f

    @property
    def thermal_origin(self) -> np.ndarray:
        """(3,) the point a +thermal arm expands about in the measurement frame: R applied to the nominal base's origin, mm."""
        from .transforms import placement

        return (placement(self.registration) @ np.append(np.asarray(self.nominal.base, float)[:3, 3], 1.0))[:3]

    def positions(self, q_rad, temperature_c=None) -> np.ndarray:
        """(N, 3) target positions, mm, at joint angles q_rad (N, J) rad: the calibration's predictions
        (a +thermal arm at ``temperature_c`` (N,) deg C, default its T0)."""
        flange = self.frames(q_rad, temperature_c)[:, -1]
        return flange[:, :3, :3] @ self.nominal.tool + flange[:, :3, 3]

    def calibrated_rows(self) -> Robot:
        """The robot whose DH table is nominal + dh_errors (ranges, signs, masses, tool kept)."""
        dh = self.nominal.dh + self.dh_errors
        joints = tuple(
            replace(j, a_mm=float(r[0]), alpha_rad=float(r[1]), theta_offset_rad=float(r[2]), d_mm=float(r[3]))
            for j, r in zip(self.nominal.joints, dh)
        )
        return replace(self.nominal, name=self.name, joints=joints, calibration=None)

    def describe(self) -> dict:
        """JSON-ready terms (result.json ``calibrated_arm``; ``arm_from_description`` reads it back)."""
        out = {
            "format": ARM_FORMAT,
            "convention": "E(b) prod_i [DH_i(nominal_i + dh_errors_i, q_link_i) E(p_i)] tool; q_link = q - 1e-6 c g(q)",
            "model": self.model,
            "robot_name": self.nominal.name,
            "name": self.name,
            "tool_offset_mm": self.nominal.tool.tolist(),
            "dh_errors": self.dh_errors.tolist(),
            "base": self.base.tolist(),
            "placements": self.placements.tolist(),
            "registration": self.registration.tolist(),
            "gravity": np.asarray(self.gravity, float).tolist(),
            "not_determined": list(self.not_determined),
        }
        if self.compliance_urad_per_nm is not None:
            out["compliance_urad_per_nm"] = self.compliance_urad_per_nm.tolist()
            out["masses"] = self.masses.describe()
        if self.gravity_terms_urad is not None:
            out["gravity_terms_urad"] = self.gravity_terms_urad.tolist()
        if self.harmonics_rad is not None:
            out["harmonics_rad"] = self.harmonics_rad.tolist()
        if self.has_thermal:
            out["thermal_alpha_per_k"] = self.thermal_alpha_per_k
            out["reference_temperature_c"] = self.reference_temperature_c
        return out


ARM_FORMAT = 1  # version of result.json's ``calibrated_arm``; another version is refused


def arm_from_description(nominal: Robot, doc, where: str = "result.json") -> CalibratedArm:
    """Inverse of ``CalibratedArm.describe`` for the nominal robot it was identified on."""
    from .masses import MassModel

    if not isinstance(doc, dict):
        raise InputError(f"{where}: has no calibrated_arm (written by calsim calibrate / run of this version)")
    if doc.get("format") != ARM_FORMAT:
        raise InputError(f"{where}: calibrated_arm format {doc.get('format')!r}, this calsim reads format {ARM_FORMAT}")
    if doc.get("robot_name") != nominal.name:
        raise InputError(f"{where}: was identified on robot {doc.get('robot_name')!r}, not {nominal.name!r}")
    try:
        masses = None
        if "masses" in doc:
            m = doc["masses"]
            masses = MassModel(tuple(m["link_mass_kg"]), tuple(tuple(c) for c in m["link_com_mm"]), float(m["payload_kg"]), tuple(m["payload_com_mm"]))
        return CalibratedArm(
            nominal.with_tool(doc["tool_offset_mm"]), np.asarray(doc["dh_errors"], float), np.asarray(doc["base"], float),
            np.asarray(doc["placements"], float),
            None if "compliance_urad_per_nm" not in doc else np.asarray(doc["compliance_urad_per_nm"], float),
            masses, str(doc.get("model", "dh")), tuple(doc.get("not_determined", ())), str(doc.get("name", "")),
            np.asarray(doc.get("gravity", [0.0, 0.0, -1.0]), float), np.asarray(doc.get("registration", np.zeros(6)), float),
            None if "gravity_terms_urad" not in doc else np.asarray(doc["gravity_terms_urad"], float),
            None if "harmonics_rad" not in doc else np.asarray(doc["harmonics_rad"], float),
            doc.get("thermal_alpha_per_k"), doc.get("reference_temperature_c"),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{where}: calibrated_arm is incomplete or malformed ({exc})") from None


def _numbers(values, shape, label: str) -> np.ndarray:
    """A new float array of ``shape``, all finite, or InputError naming ``label`` (e.g. 'calibrated arm: base')."""
    try:
        out = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{label} must be numbers") from None
    if out.shape != shape or not np.all(np.isfinite(out)):
        raise InputError(f"{label} must be {' x '.join(map(str, shape))} finite numbers, got shape {out.shape}")
    return out


def _array(values, shape, what) -> np.ndarray:
    """``_numbers``, read-only: the arm's arrays are shared by every caller."""
    out = _numbers(values, shape, f"calibrated arm: {what}")
    out.flags.writeable = False
    return out


# ---- the robot TOML ------------------------------------------------------------------------


def _num(v) -> str:
    return repr(float(v))


def _vector(values) -> str:
    return "[" + ", ".join(_num(v) for v in values) + "]"


def _deg_placement(p) -> list[float]:
    p = np.asarray(p, float)
    return [*p[:3], *np.degrees(p[3:])]


def calibrated_robot(nominal: Robot, error_table, tool_offset_mm=None) -> Robot:
    """nominal + error_table ((J, 4): da mm, dalpha rad, dtheta rad, dd mm) as a plain Robot (a DH table)."""
    table = np.asarray(error_table, dtype=float)
    if table.shape != (nominal.n_joints, 4) or not np.all(np.isfinite(table)):
        raise InputError(f"error table must be {nominal.n_joints} rows of 4 finite numbers for robot {nominal.name}, got shape {table.shape}")
    arm = nominal if tool_offset_mm is None else nominal.with_tool(tool_offset_mm)
    return CalibratedArm(arm, table).calibrated_rows()


def arm_toml(arm: CalibratedArm, notes=()) -> str:
    """The robot file of ``arm``: calibrated DH rows, plus a [calibration] table when the rows are not all of it."""
    header = [
        f"# Calibrated {toml_comment(arm.nominal.name)} ({arm.model}): nominal robot ({toml_comment(arm.nominal.source or arm.nominal.name)}) + identified terms.",
        "# Load it with --robot FILE; with its [calibration] table its forward kinematics are the calibration's predictions.",
    ]
    if arm.not_determined:
        header.append(
            "# Not determined by the data (dependent at the nominal geometry; the file holds the minimum-norm solution, "
            "so no component along what the data cannot see): "
            + toml_comment(", ".join(arm.not_determined))
        )
    header += [f"# {toml_comment(line)}" for line in notes]  # names are the user's text: escaped (files/escapes.py)
    text = "\n".join(header) + "\n" + arm.calibrated_rows().to_toml()
    if arm.is_dh_table:
        return text
    lines = ["", "[calibration]", f"model = {toml_string(arm.model)}"]
    lines.append("dh_errors = [" + ", ".join(_vector([r[0], math.degrees(r[1]), math.degrees(r[2]), r[3]]) for r in arm.dh_errors) + "]")
    lines.append(f"base_placement = {_vector(_deg_placement(arm.base))}")
    lines.append(f"registration = {_vector(_deg_placement(arm.registration))}")
    lines.append(f"gravity = {_vector(arm.gravity)}")
    lines.append("frame_placements = [" + ", ".join(_vector(_deg_placement(p)) for p in arm.placements) + "]")
    if arm.compliance_urad_per_nm is not None:
        m = arm.masses
        lines += [
            f"compliance_urad_per_nm = {_vector(arm.compliance_urad_per_nm)}",
            f"link_mass_kg = {_vector(m.link_mass_kg)}",
            "link_com_mm = [" + ", ".join(_vector(c) for c in m.link_com_mm) + "]",
            f"payload_kg = {_num(m.payload_kg)}",
            f"payload_com_mm = {_vector(m.payload_com_mm)}",
        ]
    if arm.gravity_terms_urad is not None:
        lines.append(f"gravity_terms_urad = {_vector(arm.gravity_terms_urad)}")
    if arm.harmonics_rad is not None:
        lines.append("harmonics_rad = [" + ", ".join(_vector(r) for r in arm.harmonics_rad) + "]")
    if arm.has_thermal:
        lines += [f"thermal_alpha_per_k = {_num(arm.thermal_alpha_per_k)}", f"reference_temperature_c = {_num(arm.reference_temperature_c)}"]
    lines.append("not_determined = [" + ", ".join(toml_string(n) for n in arm.not_determined) + "]")
    return text + "\n".join(lines) + "\n"


def calibrated_toml(nominal: Robot, error_table, *, not_identified=(), tool_offset_mm=None, notes=()) -> str:
    """The robot file of a DH error table (the ``dh`` model's result)."""
    arm = nominal if tool_offset_mm is None else nominal.with_tool(tool_offset_mm)
    return arm_toml(CalibratedArm(arm, np.asarray(error_table, float), not_determined=tuple(not_identified)), notes)


def parse_block(table, rows: Robot, source: str) -> dict:
    """Check a robot file's [calibration] table against its rows; returns the terms in rad (JSON-like dict)."""
    if not isinstance(table, dict):
        raise InputError(f"{source}: [calibration] must be a table")
    unknown = set(table) - set(_BLOCK_KEYS)
    if unknown:
        raise InputError(f"{source}: unknown key(s) in [calibration]: {', '.join(sorted(unknown))}")
    j = rows.n_joints

    def matrix(key, shape, default):
        return _numbers(table.get(key, default), shape, f"{source}: [calibration] {key}")

    dh = matrix("dh_errors", (j, 4), np.zeros((j, 4)))
    dh[:, 1:3] = np.radians(dh[:, 1:3])
    base = matrix("base_placement", (6,), np.zeros(6))
    registration = matrix("registration", (6,), np.zeros(6))
    places = matrix("frame_placements", (j, 6), np.zeros((j, 6)))
    base[3:], registration[3:], places[:, 3:] = np.radians(base[3:]), np.radians(registration[3:]), np.radians(places[:, 3:])
    out = {"model": str(table.get("model", "dh")), "dh_errors": dh, "base": base, "placements": places, "registration": registration,
           "gravity": matrix("gravity", (3,), [0.0, 0.0, -1.0]),
           "not_determined": tuple(str(v) for v in table.get("not_determined", ()))}
    if "compliance_urad_per_nm" in table:
        out["compliance"] = matrix("compliance_urad_per_nm", (j,), None)
        out["link_mass_kg"] = matrix("link_mass_kg", (j,), None)
        out["link_com_mm"] = matrix("link_com_mm", (j, 3), None)
        out["payload_kg"] = float(matrix("payload_kg", (), 0.0))
        out["payload_com_mm"] = matrix("payload_com_mm", (3,), [0.0, 0.0, 0.0])
    if "gravity_terms_urad" in table:
        out["gravity_terms"] = matrix("gravity_terms_urad", (2 * j * (j + 1),), None)
    if "harmonics_rad" in table:
        out["harmonics"] = matrix("harmonics_rad", (j, 4), None)
    if ("thermal_alpha_per_k" in table) != ("reference_temperature_c" in table):
        raise InputError(f"{source}: [calibration] thermal_alpha_per_k and reference_temperature_c go together")
    if "thermal_alpha_per_k" in table:
        out["thermal"] = (float(matrix("thermal_alpha_per_k", (), None)), float(matrix("reference_temperature_c", (), None)))
    return out


def arm_of_robot(robot: Robot) -> CalibratedArm:
    """The arm a robot file describes: its DH table, plus its [calibration] table's terms when it has one."""
    block = robot.calibration
    if block is None:
        return CalibratedArm(replace(robot, calibration=None), np.zeros((robot.n_joints, 4)), name=robot.name)
    from .masses import MassModel

    nominal_dh = robot.dh - block["dh_errors"]  # the rows are nominal + dh_errors; g uses the nominal geometry
    joints = tuple(
        replace(j, a_mm=float(r[0]), alpha_rad=float(r[1]), theta_offset_rad=float(r[2]), d_mm=float(r[3]))
        for j, r in zip(robot.joints, nominal_dh)
    )
    nominal = replace(robot, joints=joints, calibration=None, name=robot.name.removesuffix("-calibrated"))
    masses = None
    if "compliance" in block:
        masses = MassModel(tuple(block["link_mass_kg"].tolist()), tuple(tuple(c) for c in block["link_com_mm"].tolist()),
                           block["payload_kg"], tuple(block["payload_com_mm"].tolist()))
    return CalibratedArm(nominal, block["dh_errors"], block["base"], block["placements"], block.get("compliance"), masses,
                         block["model"], block["not_determined"], robot.name, block["gravity"], block["registration"], block.get("gravity_terms"),
                         block.get("harmonics"), *block.get("thermal", (None, None)))


__all__ = ["ARM_FORMAT", "CalibratedArm", "arm_from_description", "arm_of_robot", "arm_toml", "calibrated_robot", "calibrated_toml", "parse_block"]
