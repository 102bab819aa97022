"""validation.truth with joint effects: the noise-free held-out error against the rigid world's figure.

    python docs/scripts/truth_with_effects.py      # a few seconds; docs/world.md quotes its lines

kr10-paper, table2 errors, KR10 compliance + 0.01 deg backlash + 0.001 deg encoder steps + gear
error 2:0.05,3:0.05; sigma 0.01 mm, 40 identification / 60 held-out poses, LM, seed 0. Prints,
per model, the record's truth, the same error against MuJoCo's noise-free measurement of the
held-out poses, and against the rigid true world at the recorded angles (the old figure), mm.
"""

import numpy as np
from calsim.models import load_robot, make_world
from calsim.optim.studies.run import RunSpec, run
from calsim.sim.noise import IsotropicNoise
from calsim.sim.campaign import simulate
from calsim.sim.joint_effects import JointEffects, GearError
from calsim.sim.compliance import KR10
eff = JointEffects(compliance=KR10, backlash_deg=0.01, encoder_step_deg=0.001, gear_error=GearError.parse("2:0.05,3:0.05", 6))
world = make_world("table2", load_robot("kr10-paper"), seed=0)
for model in ("dh", "dh+compliance"):
    out = run(RunSpec(world, IsotropicNoise(0.01), poses=40, validation_poses=60, method="lm", effects=eff, model=model))
    clean = simulate(world, None, 60, noise=IsotropicNoise(0.0), seed=1, effects=eff)
    err = np.linalg.norm(out.calibration.predict(clean.q_deg) - clean.points_mm, axis=1)
    rigid = np.linalg.norm(out.calibration.predict(clean.q_deg) - world.target_positions(np.radians(clean.q_deg)), axis=1)
    v = out.record.validation
    print(model, "truth", v.truth.mean_mm, "noise-free measured", err.mean(), "rigid", rigid.mean(), "measured", v.mean_mm)
