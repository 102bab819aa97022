"""What every identification model offers, and the pieces the models share.

An identification model is a named parameter vector x (P,) with its own forward kinematics of
the measured target. Shapes and units, for every model:

    positions(x, q, tool=None) -> (K, N, 3) mm for x (K, P), (N, 3) for x (P,)
        q: (N, J) joint variables, rad, a models.kinematics.PoseSet, or (K, N, J) joint angles
        that differ per parameter vector (the compliance models' link-side angles);
        tool: (3,) or (K, 3) mm, the target in the flange frame (default the robot's)
    frames(x, q) -> (N, J+1, 4, 4) base-frame poses of the model's frames 0..J (J: the flange)
    joint_axes(x, q) -> ((N, J, 3) unit axes along which q_i turns positively, (N, J, 3) points)
    jacobian(x, q, tool=None) -> (N, 3, P) d target (mm) / d x, analytic
    fitness(x, poses, measured) -> (K,) seed eq. (1), mm
    default_bounds(length_mm=None, angle_rad=None) -> (lower (P,), upper (P,))
    names (P,), length_mask (P,) bool (True: mm; the identifiability column groups), units (P,)
    describe() -> JSON-ready dict for result.json; error_table(x) -> (J, 4) or None
    world_terms(x) -> {"dh_errors": (J, 4), "base": (6,), "placements": (J, 6)}: the arm x
        describes in the world's convention (models/world.py), exactly; the exports build on it

x = 0 is always the nominal robot. ``positions`` and ``jacobian`` are independent code paths,
so the tests hold one against central differences of the other.

``IdentificationModel`` is this contract as a ``typing.Protocol`` (the models' registry, optim/idmodels/__init__.py,
holds builders of it); ``ModelBase`` derives ``n_params``, ``fitness``, ``joint_jacobian``,
``error_table`` (None) and ``describe`` from the rest, so a new model subclassing it writes the
kinematics, the Jacobian, the names / units / length mask / bounds and ``world_terms``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from calsim.models import kinematics

if TYPE_CHECKING:
    from calsim.models.robot import Robot


@runtime_checkable
class IdentificationModel(Protocol):
    """What every identification model offers (shapes and units: the module docstring)."""

    @property
    def name(self) -> str: ...  # the registry's name, with its modifier ("dh+compliance")

    @property
    def summary(self) -> str: ...

    @property
    def robot(self) -> Robot: ...  # the nominal robot the model describes

    @property
    def names(self) -> tuple[str, ...]: ...  # (P,) parameter names

    @property
    def units(self) -> tuple[str, ...]: ...  # (P,) "mm" / "rad" / ...

    @property
    def length_mask(self) -> np.ndarray: ...  # (P,) bool: True for a length (mm)

    @property
    def n_params(self) -> int: ...  # P

    def positions(self, x, q, tool=None) -> np.ndarray: ...

    def frames(self, x, q) -> np.ndarray: ...

    def joint_axes(self, x, q) -> tuple[np.ndarray, np.ndarray]: ...

    def jacobian(self, x, q, tool=None) -> np.ndarray: ...

    def joint_jacobian(self, x, q, tool=None) -> np.ndarray: ...

    def fitness(self, x, poses, measured) -> np.ndarray: ...

    def default_bounds(self, length_mm=None, angle_rad=None) -> tuple[np.ndarray, np.ndarray]: ...

    def describe(self) -> dict: ...

    def error_table(self, x) -> np.ndarray | None: ...

    def world_terms(self, x) -> dict: ...


def bind_rows(model, dataset):
    """``model.bind_rows(dataset)`` for a model that offers it (``ModelBase``), else the model itself."""
    bind = getattr(model, "bind_rows", None)
    return model if bind is None else bind(dataset)


def select_rows(model, rows):
    """``model.select_rows(rows)`` for a model that offers it (``ModelBase``), else the model itself."""
    pick = getattr(model, "select_rows", None)
    return model if pick is None else pick(rows)


def batch(x) -> tuple[np.ndarray, bool]:
    """(K, P) float array and whether the input was a single vector (P,)."""
    x = np.asarray(x, dtype=float)
    return np.atleast_2d(x), x.ndim == 1


def joint_angles(q) -> np.ndarray:
    """The raw joint variables of a PoseSet or an array, rad."""
    return q.q if isinstance(q, kinematics.PoseSet) else np.asarray(q, dtype=float)


POSE_SETS_KEPT = 8  # pose sets a model remembers its per-pose quantities for (``per_pose_set``)


def per_pose_set(cache: dict, q_rad: np.ndarray, compute):
    """compute(q_rad) for the pose set q_rad (N, J), remembered for the last POSE_SETS_KEPT sets.

    A large campaign's Jacobian is taken in chunks of poses (optim/problem.py, JACOBIAN_CHUNK) and
    its residuals on all poses, so one LM iteration asks about 7 pose sets in turn; a cache of the
    last set alone missed every time. Each set's value is computed from that set, as before, so
    the numbers do not change; memory: POSE_SETS_KEPT values of at most the whole campaign.
    A modifier with per-pose terms (gravity torques, regressors, nominal links) keeps them here.
    """
    q_rad = np.ascontiguousarray(q_rad, dtype=float)
    key = (q_rad.shape, q_rad.tobytes())
    if key in cache:
        cache[key] = cache.pop(key)  # most recent last
    else:
        cache[key] = compute(q_rad)
        while len(cache) > POSE_SETS_KEPT:
            del cache[next(iter(cache))]
    return cache[key]


def single(out: np.ndarray, was_single: bool) -> np.ndarray:
    return out[0] if was_single else out


def screw_columns(axes: np.ndarray, points: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(N, 3, M) target displacement per unit rotation about M axes (N, M, 3) through points (N, M, 3)."""
    return np.moveaxis(np.cross(axes, target[:, None, :] - points), 2, 1)


class ModelBase:
    """The generic objective and the joint Jacobian, from ``positions`` / ``frames`` / ``joint_axes``."""

    @property
    def n_params(self) -> int:
        return len(self.names)

    def fitness(self, x, poses, measured) -> np.ndarray:
        x, one = batch(x)
        return single(np.linalg.norm(self.positions(x, poses) - measured, axis=-1).sum(axis=-1), one)

    def target(self, x, q, tool=None) -> np.ndarray:
        """(N, 3) target positions from ``frames`` (the Jacobian's own path, not ``positions``)."""
        f = self.frames(x, q)
        tool = self.robot.tool if tool is None else np.asarray(tool, dtype=float)
        return f[:, -1, :3, :3] @ tool + f[:, -1, :3, 3]

    def joint_jacobian(self, x, q, tool=None) -> np.ndarray:
        """(N, 3, J) d target (mm) / d q (rad; mm for a prismatic joint) at one parameter vector."""
        axes, points = self.joint_axes(x, q)
        out = screw_columns(axes, points, self.target(x, q, tool))
        slide = self.robot.prismatic
        if slide.any():  # a prismatic joint moves the target along its axis, mm per mm
            out[:, :, slide] = np.moveaxis(axes[:, slide], 2, 1)
        return out

    def error_table(self, x) -> np.ndarray | None:
        return None

    def bind_rows(self, dataset) -> ModelBase:
        """This model for ``dataset``'s rows: a model that needs per-row conditions (``+thermal``'s
        temperatures, thermal.py) holds them; every other model is itself."""
        return self

    def select_rows(self, rows) -> ModelBase:
        """The bound rows ``rows`` (a slice; None: none, at the reference conditions); itself unless bound."""
        return self

    def world_terms(self, x) -> dict:
        """The geometric arm of x as World terms (models/world.py): dh_errors (J, 4), base (6,), placements (J, 6)."""
        raise NotImplementedError(f"model {self.name!r} does not say how its arm is written in the world's convention")

    def describe(self) -> dict:
        lower, upper = self.default_bounds()
        return {
            "name": self.name,
            "summary": self.summary,
            "n_params": self.n_params,
            "names": list(self.names),
            "units": list(self.units),
            "default_bounds": {"lower": lower.tolist(), "upper": upper.tolist()},
        }


def symmetric_bounds(length_mask: np.ndarray, length_mm: float, angle_rad: float) -> tuple[np.ndarray, np.ndarray]:
    half = np.where(length_mask, length_mm, angle_rad)
    return -half, half


class LinkSideModel(ModelBase):
    """A geometric model evaluated at link-side joint angles: ``+compliance`` and ``+gravity``.

    A subclass holds ``geometric`` (the model it extends, whose parameters come first in x) and
    gives ``link_angles(x, q)``, the joint angles after its deflection (K, N, J) or (N, J). The
    forward kinematics, frames and axes are the geometric model's at those angles.
    """

    @property
    def robot(self):
        return self.geometric.robot

    @property
    def n_geometric(self) -> int:
        return self.geometric.n_params

    def _geo(self, x) -> np.ndarray:
        return np.asarray(x, dtype=float).reshape(-1)[: self.n_geometric]

    def positions(self, x, q, tool=None):
        x, one = batch(x)
        return single(self.geometric.positions(x[:, : self.n_geometric], self.link_angles(x, q), tool), one)

    def frames(self, x, q):
        return self.geometric.frames(self._geo(x), self.link_angles(np.asarray(x, float).reshape(-1), q))

    def joint_axes(self, x, q):
        return self.geometric.joint_axes(self._geo(x), self.link_angles(np.asarray(x, float).reshape(-1), q))

    def geometric_jacobians(self, x, q_link, tool=None) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3, P_geo) parameter and (N, 3, J) joint Jacobians of the geometric model at the link-side angles."""
        if hasattr(self.geometric, "jacobians"):  # both from one pass over the frames
            return self.geometric.jacobians(self._geo(x), q_link, tool)
        return self.geometric.jacobian(self._geo(x), q_link, tool), self.geometric.joint_jacobian(self._geo(x), q_link, tool)

    def error_table(self, x):
        return self.geometric.error_table(self._geo(x))

    def world_terms(self, x) -> dict:
        return self.geometric.world_terms(self._geo(x))

