"""The one table of identification models: name -> geometric model, plus the ``+compliance`` / ``+gravity`` options.

A model name is ``<geometric>[+compliance|+gravity]``: ``dh`` (default; the seed's 24 DH errors),
``dh-hayati``, ``joint-frames``, ``offsets`` (joint zero offsets only), each optionally ``+compliance``
(assumed masses) or ``+gravity`` (lumped compliance x mass moments, no masses; gravity.py). The CLI, studies and tests read
MODELS; ``get_model`` parses and checks a name, ``build_model`` makes the model for a robot (and a
dataset's sidecar, which may name the payload). Every model satisfies ``IdentificationModel``, the
protocol of optim/idmodels/base.py (a new model is one class; ``ModelBase`` supplies the derived
members); docs/models.md describes each.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from calsim.files.exceptions import InputError
from calsim.models.robot import Robot
from calsim.optim import defaults

from .base import IdentificationModel, ModelBase
from .compliance import CompliantModel, assumed_masses, compliant_model
from .dh import DHModel, HayatiModel, hayati_model, parallel_links
from .gravity import GravityModel, gravity_model
from .joint_frames import JointFramesModel
from .offsets import OffsetsModel

DEFAULT_MODEL = defaults.DEFAULT_MODEL  # a plain value in optim/defaults.py, so the help imports no model
COMPLIANCE = "compliance"
GRAVITY = "gravity"


@dataclass(frozen=True)
class ModelEntry:
    name: str
    build: Callable[[Robot], IdentificationModel]  # robot -> geometric model (InputError if it does not apply)
    summary: str


_ENTRIES = [
    ModelEntry("dh", DHModel, "the seed's DH errors (da, dalpha, dtheta, dd) per joint, 4J parameters"),
    ModelEntry("dh-hayati", hayati_model, "DH with Hayati's beta in place of dd on nominally parallel consecutive axes, 4J"),
    ModelEntry("joint-frames", JointFramesModel, "6-D placement error of the base and each DH frame, 6(J+1), reduced by QR"),
    ModelEntry("offsets", OffsetsModel, "joint zero offsets only: dtheta per revolute, dd per prismatic joint, J"),
]
SEVERAL_TARGETS = ("dh", "offsets")  # models whose kinematics take a target per row (several targets per pose)
MODELS: dict[str, ModelEntry] = {e.name: e for e in _ENTRIES}
# The order of richness, defined once (optim/misfit.py's suggestion reads it): a model is richer than
# another when its geometric part holds every error the other's can (offsets are dtheta / dd of dh;
# joint-frames holds any DH error; dh-hayati is dh reparametrised, the same level) and its modifier
# every joint effect the other's can (+gravity's lumped products contain +compliance's masses x c).
GEOMETRIC_LEVEL = {"offsets": 0, "dh": 1, "dh-hayati": 1, "joint-frames": 2}
MODIFIER_LEVEL = {"": 0, COMPLIANCE: 1, GRAVITY: 2}


def richer_models(name: str) -> list[str]:
    """The registered models one step richer than ``name`` (next geometric level, same modifier; same
    geometric part, next modifier), then the richest of all if not among them; [] for the richest."""
    geometric, _, modifier = str(name).strip().lower().partition("+")
    g, m = GEOMETRIC_LEVEL[geometric], MODIFIER_LEVEL[modifier]
    plus = lambda mod: f"+{mod}" if mod else ""  # noqa: E731
    g_next = min((v for v in GEOMETRIC_LEVEL.values() if v > g), default=None)
    m_next = min((v for v in MODIFIER_LEVEL.values() if v > m), default=None)
    out = [k + plus(modifier) for k, v in GEOMETRIC_LEVEL.items() if v == g_next]
    out += [geometric + plus(k) for k, v in MODIFIER_LEVEL.items() if v == m_next]
    top_g = max(GEOMETRIC_LEVEL, key=GEOMETRIC_LEVEL.get)
    top = top_g + plus(max(MODIFIER_LEVEL, key=MODIFIER_LEVEL.get))
    if out and top not in out:
        out.append(top)
    return out


MODIFIERS = {
    COMPLIANCE: "gravity-driven joint compliance, one c (urad per N m) per joint; needs masses in the robot file",
    GRAVITY: "lumped gravity compliance: compliance x link mass-moment products, 4J(J+1)/2, no masses needed (identifiable basis by QR)",
}


@dataclass(frozen=True)
class ModelSpec:
    """A parsed model name: a geometric entry and whether compliance (assumed masses) or lumped gravity compliance is added."""

    geometric: ModelEntry
    compliance: bool = False
    gravity: bool = False

    @property
    def name(self) -> str:
        return self.geometric.name + (f"+{COMPLIANCE}" if self.compliance else "") + (f"+{GRAVITY}" if self.gravity else "")

    def build(self, robot: Robot, *, meta: dict | None = None, payload_kg=None, payload_com_mm=None, mass_scale: float = 1.0, compliance_joints=None) -> IdentificationModel:
        """The model for ``robot``; the compliance part's assumed masses as ``assumed_masses`` says."""
        geometric = self.geometric.build(robot)
        if self.gravity:
            return gravity_model(geometric)
        if not self.compliance:
            return geometric
        masses = assumed_masses(robot, meta, payload_kg=payload_kg, payload_com_mm=payload_com_mm, mass_scale=mass_scale)
        return compliant_model(geometric, masses, compliance_joints)


def get_model(name: str) -> ModelSpec:
    """Parse ``<geometric>[+compliance|+gravity]``; an unknown name is an InputError listing the choices."""
    text = str(name).strip().lower()
    base, plus, modifier = text.partition("+")
    if base not in MODELS or (plus and modifier not in MODIFIERS):
        choices = ", ".join(list(MODELS) + [f"{m}+{mod}" for mod in MODIFIERS for m in MODELS])
        raise InputError(f"unknown model {name!r}; choose from {choices}")
    return ModelSpec(MODELS[base], modifier == COMPLIANCE, modifier == GRAVITY)


def build_model(name: str, robot: Robot, **options) -> IdentificationModel:
    """``get_model(name).build(robot, **options)``."""
    return get_model(name).build(robot, **options)


__all__ = [
    "COMPLIANCE", "CompliantModel", "DEFAULT_MODEL", "DHModel", "GRAVITY", "GravityModel", "gravity_model", "HayatiModel", "IdentificationModel", "JointFramesModel",
    "GEOMETRIC_LEVEL", "MODELS", "MODIFIERS", "MODIFIER_LEVEL", "richer_models",
    "ModelBase", "ModelEntry", "ModelSpec", "OffsetsModel", "SEVERAL_TARGETS", "assumed_masses", "build_model", "compliant_model", "get_model", "hayati_model",
    "parallel_links",
]
