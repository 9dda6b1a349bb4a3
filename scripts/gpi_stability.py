"""The GPI loop's stability, predicted (mjforce.study.stability) against MuJoCo.

For each control period: the critical Lambda the linearised loop predicts along
paper-gpi's path, and at the path's least stable posture; then MuJoCo, holding
that posture (a zero-length path, a constant 20 N, 30 s, joint Coulomb friction
off as the theory leaves it out, unless --keep-friction): the critical Lambda by bisection on the sign of
the force oscillation's growth rate, and the growth rate and frequency beside the
predicted mode just above it. docs/results.md, "The GPI loop in theory and in simulation".

    python scripts/gpi_stability.py [--rates 1e-4 5e-4 1e-3] [--steps 6] [--keep-friction]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from mjforce.controllers.hybrid import HybridConfig
from mjforce.engine.simulation import Simulation
from mjforce.estimators.gpi import GPIConfig
from mjforce.scenario.build import build
from mjforce.scenario.scenario import load
from mjforce.study.stability import critical_Lambda, fit_mode, least_stable, predict

HOLD_S = 30.0
FIT_FROM_S = 10.0


def paper_sim(dt: float, extra: list[str] = ()) -> Simulation:
    return build(load("paper-gpi", [f"simulation.control_dt_s={dt}", *extra]))


def hold(point: np.ndarray, Lambda: float, dt: float, friction: bool = False) -> tuple[float, float, bool]:
    """(growth 1/s, frequency Hz, contact lost at the end) of MuJoCo holding the point;
    friction: keep the joints' Coulomb friction."""
    p = f"[{point[0]:.12g}, {point[1]:.12g}]"
    sim = paper_sim(
        dt,
        [
            f"task.start={p}",
            f"task.end={p}",
            'force.profile="constant"',
            "force.value_N=20.0",
            f"task.tf_s={HOLD_S}",
            f"simulation.duration_s={HOLD_S}",
            f"estimator.params.Lambda={Lambda}",
            f"simulation.record_every={max(1, round(1e-3 / dt))}",
            *([] if friction else ["model.joint_coulomb=[0.0, 0.0]"]),
        ],
    )
    s = sim.run().series
    growth, freq = fit_mode(s["t_s"], s["force_N"], FIT_FROM_S)
    lost = bool(np.all(s["force_N"][s["t_s"] > HOLD_S - 5.0] == 0.0))
    return growth, freq, lost


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", type=float, nargs="+", default=[1e-4, 5e-4, 1e-3])
    ap.add_argument("--steps", type=int, default=6, help="bisection steps in MuJoCo")
    ap.add_argument("--keep-friction", action="store_true", help="keep the joints' Coulomb friction in MuJoCo")
    args = ap.parse_args()
    hy = HybridConfig(Kp=1000.0, Kv=10.0, Ki=990.0, kFi=0.5)  # paper-gpi's
    print("control period | predicted Lambda_c: path, worst posture | MuJoCo Lambda_c | "
          "1.05 x predicted: growth 1/s and Hz, predicted / MuJoCo")  # fmt: skip
    for dt in args.rates:
        sim = paper_sim(dt)
        dyn, surf = sim.robot.dynamics, sim.surface
        plan = sim.task.table(np.arange(sim.config.t_eval_s, sim.config.duration_s + 1e-9, 0.1)).qd
        path_c = critical_Lambda(dyn, surf, plan, GPIConfig(), hy, dt)
        _, worst = least_stable(dyn, surf, plan, GPIConfig(Lambda=path_c * 0.99), hy, dt)
        q = plan[worst]
        point = dyn.tip_position(q)[:2]
        pred_c = critical_Lambda(dyn, surf, q[None, :], GPIConfig(), hy, dt)
        lo, hi = 0.8 * pred_c, 1.25 * pred_c
        for _ in range(args.steps):
            mid = math.sqrt(lo * hi)
            growth, _, lost = hold(point, mid, dt, args.keep_friction)
            lo, hi = (mid, hi) if lost or growth >= 0 else (lo, mid)
        lam = 1.05 * pred_c
        mode = predict(dyn, surf, q, GPIConfig(Lambda=lam), hy, dt).least_damped
        growth, freq, _ = hold(point, lam, dt, args.keep_friction)
        print(f"{dt:g} s | {path_c:.2f}, {pred_c:.2f} at x = ({point[0]:.3f}, {point[1]:.3f}) m | "
              f"{lo:.2f} to {hi:.2f} | {mode.s.real:+.3f} / {growth:+.3f}, {mode.frequency_hz:.3f} / {freq:.3f}",
              flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
