"""docs/models.md's lumped-gravity table: +gravity against +compliance when the assumed masses are wrong.

World (per repeat r): the realistic error set of seed r (docs/world.md) with the kr10 joint
compliance (sim/compliance.py), its link masses each scaled by a factor drawn from U[0.7, 1.3]
and a 10 kg payload whose centre of mass sits 30 mm (random direction) off the nominal
(0, 0, 100) mm. Identification: N poses, sigma 0.01 mm isotropic, LM; held out: 200 poses against
the true (noise-free, sagged) positions.

Models: joint-frames+compliance with the robot file's masses and the nominal payload centre
(what the user believes: wrong), the same with the world's own masses and payload (exact), and
joint-frames+gravity (no masses). "floor": the exact model's predicted held-out mean error at
the true sigma (optim/uncertainty.py); each figure is the held-out mean over that floor.

    python docs/scripts/gravity_study.py --repeats 10
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from calsim.models.error_sets import make_world
from calsim.models.masses import mass_model
from calsim.models.robot import load_robot
from calsim.optim.idmodels import build_model, compliant_model
from calsim.optim.idmodels.joint_frames import JointFramesModel
from calsim.optim.local import LevenbergMarquardt
from calsim.optim.model_selection import RidgeLeastSquares, select
from calsim.optim.problem import Problem
from calsim.optim.uncertainty import parameter_uncertainty
from calsim.sim.campaign import simulate
from calsim.sim.compliance import KR10
from calsim.sim.joint_effects import JointEffects
from calsim.sim.noise import IsotropicNoise

SIGMA_MM = 0.01
HELD_OUT = 200
NOMINAL_COM = np.array([0.0, 0.0, 100.0])


def world_of(robot, repeat: int):
    rng = np.random.default_rng(np.random.SeedSequence([repeat, 0x47524156]))
    scale = rng.uniform(0.7, 1.3, robot.n_joints)
    shift = rng.standard_normal(3)
    com = NOMINAL_COM + 30.0 * shift / np.linalg.norm(shift)
    compliance = replace(KR10, link_mass_kg=tuple(float(m) for m in np.array(KR10.link_mass_kg) * scale), payload_com_mm=tuple(float(v) for v in com))
    return make_world("realistic", robot, seed=repeat), JointEffects(compliance=compliance), compliance


def one(robot, repeat: int, n: int) -> dict:
    world, effects, compliance = world_of(robot, repeat)
    ident = simulate(world, n_poses=n, noise=IsotropicNoise(SIGMA_MM), seed=repeat, effects=effects)
    held = simulate(world, n_poses=HELD_OUT, noise=IsotropicNoise(0.0), seed=10_000 + repeat, effects=effects)
    geometric = JointFramesModel(robot)
    believed = compliant_model(geometric, mass_model(robot, payload_kg=10.0, payload_com_mm=NOMINAL_COM))
    true_masses = replace(mass_model(robot, payload_kg=compliance.payload_kg, payload_com_mm=compliance.payload_com_mm), link_mass_kg=compliance.link_mass_kg)
    exact = compliant_model(geometric, true_masses)
    out = {}
    for name, model in (("compliance, believed masses", believed), ("compliance, exact masses", exact), ("gravity (no masses)", build_model("joint-frames+gravity", robot))):
        problem = Problem.from_dataset(robot, ident, model=model)
        fit = LevenbergMarquardt().solve(problem)
        val = problem.for_dataset(held)
        out[name] = float(val.position_errors(fit.x).mean())
        if model is exact:
            x0 = np.zeros(problem.n_params)
            out["floor"] = parameter_uncertainty(problem, x0, sigma_mm=SIGMA_MM).predict(val.jacobian(x0).reshape(HELD_OUT, 3, -1))["mean_mm"]
        if name.startswith("gravity"):
            out["gravity rank"] = int(fit.identified.sum())
            x0 = np.zeros(problem.n_params)
            out["gravity own floor"] = parameter_uncertainty(problem, x0, sigma_mm=SIGMA_MM).predict(val.jacobian(x0).reshape(HELD_OUT, 3, -1))["mean_mm"]
            chosen = select(robot, ident, models=["joint-frames+gravity"], ridge="auto", folds=5)
            ridge_fit = RidgeLeastSquares(chosen.ridge).solve(problem) if chosen.ridge else fit
            out["gravity, ridge by 5-fold CV"] = float(val.position_errors(ridge_fit.x).mean())
            out["ridge"] = chosen.ridge
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--poses", default="50,100")
    args = parser.parse_args()
    robot = load_robot("kr10-paper")
    start = time.perf_counter()
    for n in (int(v) for v in args.poses.split(",")):
        rows = [one(robot, r, n) for r in range(args.repeats)]
        floor = np.array([r["floor"] for r in rows])
        print(f"N = {n}: exact floor median {np.median(floor):.4f} mm; identifiable gravity basis {rows[0]['gravity rank']} (with joint-frames)")
        own = np.array([r["gravity own floor"] for r in rows]) / floor
        print(f"  gravity model's own predicted floor: x exact floor median {np.median(own):.2f}; ridge chosen: {sorted({r['ridge'] for r in rows})}")
        for name in ("compliance, believed masses", "compliance, exact masses", "gravity (no masses)", "gravity, ridge by 5-fold CV"):
            ratio = np.array([r[name] for r in rows]) / floor
            held = np.array([r[name] for r in rows])
            print(f"  {name:30s} held-out mean {np.median(held):.4f} mm, x floor median {np.median(ratio):.2f} (range {ratio.min():.2f}-{ratio.max():.2f})")
    print(f"{time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
