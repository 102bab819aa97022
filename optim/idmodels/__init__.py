"""The one table of identification models: name -> geometric model, plus the modifiers that chain onto it.

A model name is ``<geometric>[+modifier...]``: ``dh`` (default; the seed's 24 DH errors),
``dh-hayati``, ``joint-frames``, ``offsets`` (joint zero offsets only), followed by any of
``+compliance`` (assumed masses) or ``+gravity`` (lumped compliance x mass moments, no masses;
gravity.py), ``+harmonics`` (joint transmission errors, harmonics.py) and ``+thermal`` (lengths
scale with temperature, thermal.py), e.g. ``dh+gravity+harmonics``, ``joint-frames+harmonics+thermal``.
The joint-angle modifiers compose as terms of one chain (chain.py), ``+thermal`` wraps the
result; a name is written in the canonical order (sag, harmonics, thermal). A single
``+compliance`` / ``+gravity`` keeps its own model class (compliance.py, gravity.py). The CLI, studies and tests read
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
from .chain import ChainModel, CompliantTerm, GravityTerm
from .compliance import CompliantModel, assumed_masses, compliant_model
from .dh import DHModel, HayatiModel, hayati_model, parallel_links
from .gravity import GravityModel, gravity_model
from .harmonics import HarmonicTerm
from .joint_frames import JointFramesModel
from .offsets import OffsetsModel
from .thermal import ThermalModel

DEFAULT_MODEL = defaults.DEFAULT_MODEL  # a plain value in optim/defaults.py, so the help imports no model
COMPLIANCE = "compliance"
GRAVITY = "gravity"
HARMONICS = "harmonics"
THERMAL = "thermal"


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
    geometric part, next modifier), then the richest of all if not among them; [] for the richest.
    The order is over the geometric part and the sag modifier; ``+harmonics`` / ``+thermal`` in
    ``name`` are kept on every suggestion."""
    spec = get_model(name)
    geometric = spec.geometric.name
    modifier = COMPLIANCE if spec.compliance else GRAVITY if spec.gravity else ""
    extras = "".join(f"+{m}" for m in (HARMONICS, THERMAL) if getattr(spec, m))
    g, m = GEOMETRIC_LEVEL[geometric], MODIFIER_LEVEL[modifier]
    plus = lambda mod: (f"+{mod}" if mod else "") + extras  # noqa: E731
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
    HARMONICS: "joint transmission errors: a sin q + b cos q + c sin 2q + d cos 2q per revolute joint, 4 per joint, rad",
    THERMAL: "thermal expansion: all lengths scale by 1 + alpha (T - T0), alpha ppm/K; needs --temperature-column",
}
CANONICAL_ORDER = (COMPLIANCE, GRAVITY, HARMONICS, THERMAL)  # how a chain's name is written


@dataclass(frozen=True)
class ModelSpec:
    """A parsed model name: a geometric entry and its modifiers (compliance with assumed masses or
    lumped gravity compliance; joint harmonics; thermal expansion)."""

    geometric: ModelEntry
    compliance: bool = False
    gravity: bool = False
    harmonics: bool = False
    thermal: bool = False

    @property
    def modifiers(self) -> tuple[str, ...]:
        """The modifiers in canonical order."""
        return tuple(m for m in CANONICAL_ORDER if getattr(self, m))

    @property
    def name(self) -> str:
        return self.geometric.name + "".join(f"+{m}" for m in self.modifiers)

    def build(self, robot: Robot, *, meta: dict | None = None, payload_kg=None, payload_com_mm=None, mass_scale: float = 1.0, compliance_joints=None) -> IdentificationModel:
        """The model for ``robot``; the compliance part's assumed masses as ``assumed_masses`` says."""
        geometric = self.geometric.build(robot)
        masses = lambda: assumed_masses(robot, meta, payload_kg=payload_kg, payload_com_mm=payload_com_mm, mass_scale=mass_scale)  # noqa: E731
        if not (self.harmonics or self.thermal):  # the single modifiers keep their own classes
            if self.gravity:
                return gravity_model(geometric)
            if not self.compliance:
                return geometric
            return compliant_model(geometric, masses(), compliance_joints)
        terms = []
        if self.compliance:
            terms.append(CompliantTerm(compliant_model(geometric, masses(), compliance_joints)))
        if self.gravity:
            terms.append(GravityTerm(gravity_model(geometric)))
        if self.harmonics:
            if not HarmonicTerm(robot).joints:
                raise InputError(f"+harmonics: robot {robot.name} has no revolute joint")
            terms.append(HarmonicTerm(robot))
        model = ChainModel(geometric, tuple(terms)) if terms else geometric
        return ThermalModel(model) if self.thermal else model

    def refusal(self, fmt: str) -> str | None:
        """The one line refusing export format ``fmt`` ("urdf" / "mjcf") for this model, or None when it can write it.
        Each modifier states what an exporter can express of it (chain.py, harmonics.py, thermal.py)."""
        stated = {COMPLIANCE: CompliantTerm, GRAVITY: GravityTerm, HARMONICS: HarmonicTerm, THERMAL: ThermalModel}
        for m in self.modifiers:
            if fmt not in stated[m].exports:
                return stated[m].refusal.format(model=self.name)
        return None


def get_model(name: str) -> ModelSpec:
    """Parse ``<geometric>[+modifier...]``; an unknown name is an InputError listing the choices."""
    text = str(name).strip().lower()
    base, *mods = text.split("+")
    known = base in MODELS and all(m in MODIFIERS for m in mods) and len(set(mods)) == len(mods)
    if not known:
        choices = ", ".join(list(MODELS) + [f"{m}+{mod}" for mod in MODIFIERS for m in MODELS])
        raise InputError(f"unknown model {name!r}; choose from {choices}, or a chain of modifiers (dh+gravity+harmonics), each once")
    if COMPLIANCE in mods and GRAVITY in mods:
        raise InputError(f"model {name!r}: +compliance and +gravity are two models of the same sag; choose one")
    return ModelSpec(MODELS[base], *(m in mods for m in (COMPLIANCE, GRAVITY, HARMONICS, THERMAL)))


def build_model(name: str, robot: Robot, **options) -> IdentificationModel:
    """``get_model(name).build(robot, **options)``."""
    return get_model(name).build(robot, **options)


__all__ = [
    "CANONICAL_ORDER", "ChainModel", "HARMONICS", "HarmonicTerm", "THERMAL", "ThermalModel",
    "COMPLIANCE", "CompliantModel", "DEFAULT_MODEL", "DHModel", "GRAVITY", "GravityModel", "gravity_model", "HayatiModel", "IdentificationModel", "JointFramesModel",
    "GEOMETRIC_LEVEL", "MODELS", "MODIFIERS", "MODIFIER_LEVEL", "richer_models",
    "ModelBase", "ModelEntry", "ModelSpec", "OffsetsModel", "SEVERAL_TARGETS", "assumed_masses", "build_model", "compliant_model", "get_model", "hayati_model",
    "parallel_links",
]
