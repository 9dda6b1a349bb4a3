"""What a study's ``theory`` key draws: the prediction for each point beside what it measured.

Each theory takes the study and its results (results.csv's rows) and returns
``Theory``: the rows of theory.csv, lines and curves to draw on the study's figures, the
extra metrics to plot, and predicted-against-measured pairs for a scatter figure.

- ``gpi-stability`` (mjforce.study.stability): the GPI loop's critical Lambda and damping lines.
- ``contact-lift`` (mjforce.world.contact): along the plan, the largest lift ratio
  rho = mu b_f |v_t| / ((1 - d)/d A^ f_n) of the point's contact (b_f its friction rows' damping:
  its own with the elliptic cone, the normal row's with the pyramidal one), the friction at which
  it reaches 1, drawn per scenario where it applies, and atan(mu), the tilt of the sliding
  contact force that the paper's gradient estimate follows.
- ``model-error`` (mjforce.world.model_error): the GPI force estimate's static bias
  -n . J^-T (g_truth - g_model), averaged over the plan, against the measured mean.
- ``surface-error`` (mjforce.world.surface_error): the planned path's RMS distance from the true
  surface, a floor under the position error (the tip stays on the true surface), and the push
  along the normal that the hybrid law's unprojected -Kp e1 makes from a plan off the surface.
- ``stiffness`` (mjforce.world.contact): the stiffest surface the physics step integrates, and the
  static penetration max(lambda_d) / K against the measured largest penetration.
- ``force-loop`` (mjforce.study.force_loop): each force law's loop along the normal as a linear
  sampled model (the tip's mass on the surface's spring and damper, the law's gains, the control
  period's hold): its -3 dB bandwidth against the chirp's measured one, and where it is unstable.
- ``elastic-joint`` (mjforce.study.elastic_loop): the hybrid law's joint loop on elastic joints,
  linearised about the plan's postures and sampled at the control period: the joint stiffnesses
  at which it turns unstable, with an ideal velocity and with a backward difference, against
  the points that failed.
- ``normal-lag`` (mjforce.engine.normals): on a freeform surface the true normal turns at the rate
  kappa v (the profile's curvature times the tip's speed along the plan); a normal estimate that
  follows it through a first-order filter of bandwidth w_c lags it by kappa v / w_c rad. Its RMS
  over the slide is the predicted normal error; for each wavelength, the amplitude where it
  reaches 2 degrees is drawn. w_c: the loop's normal estimator's 2 pi normal_bandwidth_hz; GPI's
  eq. (20) gain gamma lambda / (lambda + epsilon) at the desired force; none for a known normal.
  A normal from a model-based force estimate (GPI) has a floor besides: the joints' Coulomb
  friction, which the model leaves out, is in the estimated force, J^-T tau_F with tau_F =
  Fc sign(qdot) along the plan (GPI with ``model_coulomb``: none, the model holds it); its part along
  the surface over lambda_d tilts the normal by atan(t . J^-T tau_F / lambda_d) (RMS over the
  slide); lag and tilt are added as squares.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from mjforce.engine.simulation import Simulation
    from mjforce.study.study import Study


@dataclass
class Theory:
    """What a theory adds to a study's outputs.

    Attributes:
        table: the rows of theory.csv.
        overlay: for the figures: {"axis": key, "lines": {label: {other axis value: position}},
            "curves": {metric: {label: (xs, ys)}}} (mjforce.outputs.figures.study_figures).
        overlays: per scenario (a study of several), that scenario's overlay.
        metrics: metrics to plot beside the study's main ones.
        pairs: (title, x label, y label, [(predicted, measured, label)]) for a scatter figure.
    """

    table: list[dict[str, Any]]
    overlay: dict[str, Any] | None = None
    metrics: tuple[str, ...] = ()
    pairs: list[tuple[str, str, str, list[tuple[float, float, str]]]] = field(default_factory=list)
    #: a study of several scenarios: each one's overlay for its own figures, where it differs
    overlays: dict[str, dict[str, Any]] = field(default_factory=dict)


def _window(sim: Simulation, step_s: float = 0.01) -> np.ndarray:
    cfg = sim.config
    return np.arange(cfg.t_eval_s, cfg.duration_s + 1e-9, step_s)


def _row(rows: list[dict], index: int) -> dict | None:
    """The results row of point ``index``, or None if it has none (not finished)."""
    return next((r for r in rows if r.get("index") == index), None)


def _measured(got: dict | None, key: str, row: dict, pairs: list, predicted: float, label: str) -> None:
    """A point's measured ``key`` (its results row ``got``; None: not finished) into its theory row
    as simulated_<key>, and (predicted, measured) into the scatter's pairs where the run ended ok
    in contact."""
    from mjforce.engine.metrics import failed_or_lost

    if got is None:
        return
    measured = got.get(key)
    row[f"simulated_{key}"] = measured
    if isinstance(measured, float) and not failed_or_lost(got):
        pairs.append((predicted, measured, label))


def _label(p: Any) -> str:
    from mjforce.study.study import SCENARIO_AXIS

    return ", ".join(f"{k}={v}" if k != SCENARIO_AXIS else str(v) for k, v in p.values.items())


def _friction_damping(mj: Any, pair: int, cone: str, b_f: float, d: float) -> float | None:
    """The friction rows' damping b_f a point's contact has, 1/s: its own (``contact.
    friction_damping_per_s``) with the elliptic cone; with the pyramidal cone, whose edges mix
    the normal row's reference into friction, the normal row's b = 2 / (d t_c), d the impedance
    with friction and t_c the row's time constant (at least 2 dt); None where that row is a set
    stiffness (no time constant)."""
    if cone == "elliptic":
        return b_f
    timeconst = float(mj.pair_solref[pair, 0])
    if timeconst <= 0:
        return None
    return 2.0 / (d * max(timeconst, 2.0 * mj.opt.timestep))


def contact_lift(study: Study, rows: list[dict]) -> Theory:
    """The friction at which each point's contact lifts off along its plan (rho = 1), one line per
    scenario (and per value of a second axis) where the points' contacts give it, and atan(mu)."""
    from mjforce.scenario.build import build, contact_model
    from mjforce.study.study import SCENARIO_AXIS
    from mjforce.world import contact

    table, mus = [], set()
    lift = "predicted lift-off (rho = 1)"
    # a second axis besides friction (and the scenarios, which get figures of their own): a line per value
    others = [a.key for a in study.axes if len(a.values) > 1 and a.key not in ("surface.friction", SCENARIO_AXIS)]
    by_scenario: dict[Any, dict[Any, float]] = {}
    for p in study.points:
        sim = build(p.scenario)
        cm = contact_model(p.scenario)
        mj = sim.robot.mj
        ref = sim.task.table(_window(sim))
        dyn = sim.robot.dynamics
        speed = np.array(
            [np.linalg.norm(dyn.tip_jacobian(q)[: sim.dim] @ v) for q, v in zip(ref.qd, ref.qd_dot, strict=True)]
        )
        pair = contact.pair_of(mj, sim.robot.surface_geom, sim.robot.tip_geom)
        # the impedance with friction (a frictionless point keeps the model's, but its value is
        # where friction would lift this contact)
        d = cm.impedance if cm.impedance is not None else contact.FRICTION_IMPEDANCE
        b_f = _friction_damping(mj, pair, cm.cone, cm.friction_damping_per_s, d)
        a_hat = contact.tip_inv_weight(mj, pair)
        mu = float(p.scenario["surface.friction"])
        mus.add(mu)
        # rho is linear in mu: its largest value along the plan per unit of friction
        impratio = float(mj.opt.impratio)  # MuJoCo's, as apply wrote it (mu_c = mu / sqrt(impratio))
        per_mu = (
            max(contact.lift_ratio(1.0, b_f, v, d, a_hat, f, impratio) for v, f in zip(speed, ref.force_N, strict=True))
            if b_f is not None
            else math.nan
        )
        row = {"point": p.index, "case": _label(p), "friction": mu, "friction_damping_per_s": b_f,
               "predicted_lift_friction": 1.0 / per_mu if per_mu > 0 else math.inf,
               "predicted_max_rho": mu * per_mu, "predicted_lift": bool(mu * per_mu > 1.0),
               "predicted_tilt_deg": math.degrees(math.atan(mu))}  # fmt: skip
        got = _row(rows, p.index)
        if got is not None:
            row["simulated_contact_lost_s"] = got.get("contact_lost_s")
            row["simulated_rms_normal_estimate_error_deg"] = got.get("rms_normal_estimate_error_deg")
        table.append(row)
        if math.isfinite(per_mu) and per_mu > 0:  # a line only where the theory applies to the point
            at = p.values.get(others[0]) if len(others) == 1 else None
            by_scenario.setdefault(p.values.get(SCENARIO_AXIS), {}).setdefault(at, 1.0 / per_mu)
    xs = np.linspace(0.0, max(mus), 50)
    curves = {
        "rms_normal_estimate_error_deg": {
            "atan(mu): the sliding force's tilt (eq. 20 follows it)": (xs, np.degrees(np.arctan(xs)))
        }
    }

    def overlay(lines: dict[Any, float] | None) -> dict[str, Any]:
        return {"axis": "surface.friction", "lines": {lift: lines} if lines else {}, "curves": curves}

    first = next(iter(by_scenario.values()), None)
    per = {name: overlay(lines) for name, lines in by_scenario.items() if name is not None}
    metrics = ("rms_normal_estimate_error_deg", "rms_tangential_position_error_m")
    return Theory(table, overlay(first if not per else None), metrics, overlays=per)


def model_error_bias(study: Study, rows: list[dict]) -> Theory:
    from mjforce.scenario.build import build, load_model, model_error_of
    from mjforce.study import stability
    from mjforce.world import model_error

    table, pairs = [], []
    for p in study.points:
        sim = build(p.scenario)
        row: dict[str, Any] = {"point": p.index, "case": _label(p)}
        got = _row(rows, p.index)
        if got is not None:
            row["simulated_mean_force_error_N"] = got.get("mean_force_error_N")
        if sim.config.force_source != "estimator":  # a measured force: nothing to predict
            table.append(row)
            continue
        err = model_error_of(p.scenario)
        truth = model_error.with_payload(load_model(p.scenario).dynamics, err.payload_kg, err.payload_offset_m)
        ref = sim.task.table(_window(sim))
        normals = np.array([sim.surface.normal(x[: sim.dim]) for x in ref.xd])
        predicted = model_error.mean_force_bias_N(truth, sim.robot.dynamics, ref.qd, normals)
        row["predicted_force_estimate_bias_N"] = predicted
        try:  # the linearised loop with the arm as it is and the observer's model as given
            gpi, hybrid, source = stability.scheme(sim)
            dt = sim.config.control_dt_s
            preds = [stability.predict(sim.robot.dynamics, sim.surface, q, gpi, hybrid, dt, source, plant=truth)
                     for q in stability.plan_postures(sim)]  # fmt: skip
            row["predicted_least_damping"] = min(min(m.damping for m in pr.modes) for pr in preds)
        except ValueError:  # not the GPI scheme: no loop theory
            pass
        _measured(got, "mean_force_estimate_error_N", row, pairs, predicted, _label(p))
        table.append(row)
    scatter = (
        "GPI force estimate bias from a model error",
        "predicted -n . J^-T Delta g [N]",
        "measured mean [N]",
        pairs,
    )
    return Theory(table, None, ("mean_force_estimate_error_N", "mean_force_error_N"), [scatter] if pairs else [])


def surface_error_floor(study: Study, rows: list[dict]) -> Theory:
    from mjforce.scenario.build import build

    table, pairs = [], []
    for p in study.points:
        sim = build(p.scenario)
        ref = sim.task.table(_window(sim))
        floor = float(np.sqrt(np.mean(sim.surface.distances(ref.xd[:, : sim.dim]) ** 2)))
        row = {"point": p.index, "case": _label(p), "predicted_position_error_floor_m": floor}
        # eq. (29)'s -Kp e1 is not projected: a plan off the surface by delta along n pushes the
        # tip along n with n . J^-T Kp J^-1 n delta at the start, against the force law's lambda_d
        q0 = sim.task.reference(0.0).qd
        J = sim.robot.dynamics.tip_jacobian(q0)[: sim.dim]
        Kp = getattr(sim.controller.config, "Kp", None)
        if Kp is not None and J.shape[0] == J.shape[1]:
            n0 = sim.surface.normal(sim.robot.dynamics.tip_position(sim.q0)[: sim.dim])
            gap = float(sim.surface.distance(sim.task.reference(0.0).xd[: sim.dim]))  # the plan's start
            K = np.diag(np.broadcast_to(np.asarray(Kp, dtype=float), (sim.robot.n,)))
            row["predicted_start_push_N"] = gap * float(n0 @ np.linalg.solve(J.T, K @ np.linalg.solve(J, n0)))
            row["desired_start_force_N"] = sim.task.reference(0.0).force_N
        got = _row(rows, p.index)
        if got is not None:
            row["simulated_rms_position_error_m"] = got.get("rms_position_error_m")
            row["simulated_rms_tangential_position_error_m"] = got.get("rms_tangential_position_error_m")
            measured = got.get("rms_position_error_m")
            if isinstance(measured, float) and got.get("status") == "ok":
                pairs.append((1e3 * floor, 1e3 * measured, _label(p)))
        table.append(row)
    scatter = ("position error against the plan's distance from the true surface",
               "predicted floor: RMS distance of the plan from MuJoCo's surface [mm]",
               "measured RMS position error [mm]", pairs)  # fmt: skip
    return Theory(table, None, ("rms_tangential_position_error_m",), [scatter] if pairs else [])


def stiffness(study: Study, rows: list[dict]) -> Theory:
    from mjforce.scenario.build import build, plan_inv_masses
    from mjforce.world import contact

    table, limit, stiff = [], None, set()
    for p in study.points:
        sim = build(p.scenario)
        K = float(p.scenario["surface.stiffness_N_per_m"])
        stiff.add(K)
        a_start, a_max = plan_inv_masses(sim.robot, sim.surface, sim.task)
        zeta = float(p.scenario["surface.damping_ratio"])
        limit = contact.stiffness_limit_N_per_m(a_start, sim.config.physics_dt_s, a_max, zeta)
        f_max = float(np.max(sim.task.table(_window(sim)).force_N))
        row = {"point": p.index, "case": _label(p), "stiffness_N_per_m": K, "predicted_static_penetration_m": f_max / K,
               "stiffness_limit_N_per_m": limit}  # fmt: skip
        got = _row(rows, p.index)
        if got is not None:
            row["simulated_max_penetration_m"] = got.get("max_penetration_m")
        table.append(row)
    f_max = max(r["predicted_static_penetration_m"] * r["stiffness_N_per_m"] for r in table)
    xs = np.geomspace(min(stiff), max(stiff), 50)
    overlay = {"axis": "surface.stiffness_N_per_m",
               "lines": {"the stiffest the physics step integrates": {None: limit}},
               "curves": {"max_penetration_m": {"static: max(lambda_d) / K": (xs, f_max / xs)}}}  # fmt: skip
    return Theory(table, overlay, ("max_penetration_m",))


#: the normal error the surface-waviness study's line marks, degrees
NORMAL_LAG_LINE_DEG = 2.0


def normal_bandwidth_rad_s(sim: Simulation) -> float | None:
    """w_c, the rate at which the scheme's normal follows a turning one, rad/s (``normal-lag``)."""
    from mjforce.engine import normals

    source = sim.config.normal_source
    if source in normals.SOURCES:
        return 2.0 * math.pi * sim.config.normal_bandwidth_hz
    plugin = {"estimator": sim.estimator, "observer": sim.observer}.get(source)
    c = getattr(plugin, "config", None)
    if c is not None and hasattr(c, "gamma") and getattr(c, "estimate_normal", True):
        f = float(np.max(sim.task.table(_window(sim)).force_N))
        return float(c.gamma) * f / (f + float(c.epsilon_N))
    return None


def _plan_speed(sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
    """The plan's x (m) and tip speed (m/s) over the slide, every 5 ms: what the normal's turn rate
    is taken along (``_turn_rate_rms``)."""
    task = sim.task
    ref = task.table(np.arange(task.t_slide, task.t_retract, 0.005))
    v = np.array([np.linalg.norm(sim.robot.dynamics.tip_jacobian(q)[: sim.dim] @ qd) for q, qd in
                  zip(ref.qd, ref.qd_dot, strict=True)])  # fmt: skip
    return ref.xd[:, 0], v


def _turn_rate_rms(
    sim: Simulation, amplitude_m: float | None = None, plan: tuple[np.ndarray, np.ndarray] | None = None
) -> float:
    """The RMS over the slide of kappa v, the rate the true normal turns at under the plan, rad/s
    (the wave's curvature h'' / (1 + h'^2)^1.5 at the plan's x; ``amplitude_m``: of another
    amplitude, the rest the same; ``plan``: ``_plan_speed(sim)``, if computed already)."""
    from mjforce.world.freeform import Wave

    surface = sim.surface
    if not isinstance(surface, Wave):
        raise ValueError("the normal's turn rate is the wave's")
    x, v = _plan_speed(sim) if plan is None else plan
    A = surface.amplitude_m if amplitude_m is None else amplitude_m
    k = 2 * math.pi / surface.wavelength_m
    arg = k * x + surface.phase_rad
    h1, h2 = A * k * np.cos(arg), -A * k * k * np.sin(arg)
    kappa = np.abs(h2) / (1 + h1 * h1) ** 1.5
    return float(np.sqrt(np.mean((kappa * v) ** 2)))


def _friction_tilt_deg(sim: Simulation) -> float:
    """RMS over the slide of atan(t . J^-T tau_F / lambda_d): the tilt the joints' Coulomb friction
    (the truth's, MuJoCo's frictionloss, which GPI's model leaves out; its viscous part is in the
    model) gives a force estimated from the model (``normal-lag``), degrees."""
    task, m = sim.task, sim.robot.mj
    ref = task.table(np.arange(task.t_slide, task.t_retract, 0.005))
    out = []
    for q, qd, x, f in zip(ref.qd, ref.qd_dot, ref.xd, ref.force_N, strict=True):
        tau = np.asarray(m.dof_frictionloss[: len(qd)]) * np.sign(qd)  # the viscous part is in the model (D)
        J = sim.robot.dynamics.tip_jacobian(q)[: sim.dim]
        force = np.linalg.lstsq(J.T, tau, rcond=None)[0]
        n = sim.surface.normal(sim.surface.closest_point(x))
        t = np.array([n[1], -n[0]]) if sim.dim == 2 else force - (force @ n) * n
        t = t / max(float(np.linalg.norm(t)), 1e-300)
        out.append(math.atan2(abs(float(force @ t)), float(f)))
    return math.degrees(float(np.sqrt(np.mean(np.square(out)))))


def normal_lag(study: Study, rows: list[dict]) -> Theory:
    """The predicted normal error kappa v / w_c per point, and per scenario the line along the
    amplitude (for each wavelength) where it reaches NORMAL_LAG_LINE_DEG."""
    from mjforce.scenario.build import build
    from mjforce.study.study import SCENARIO_AXIS
    from mjforce.world.freeform import Wave
    from mjforce.world.task import ContactTask

    table, pairs, lines = [], [], {}
    label = f"predicted: the normal error reaches {NORMAL_LAG_LINE_DEG:g} deg"
    for p in study.points:
        sim = build(p.scenario)
        row: dict[str, Any] = {"point": p.index, "case": _label(p)}
        wc = normal_bandwidth_rad_s(sim)
        if isinstance(sim.surface, Wave) and wc is not None and isinstance(sim.task, ContactTask):
            plan = _plan_speed(sim)  # the plan does not depend on the wave: once for the bisection
            rate = _turn_rate_rms(sim, plan=plan)
            lag = math.degrees(rate / wc)
            plugin = {"estimator": sim.estimator, "observer": sim.observer}.get(sim.config.normal_source)
            modelled = getattr(getattr(plugin, "config", None), "model_coulomb", False)  # GPI's option
            tilt = _friction_tilt_deg(sim) if plugin is not None and not modelled else 0.0
            predicted = math.hypot(lag, tilt)
            row.update({"normal_bandwidth_rad_s": wc, "turn_rate_rms_rad_s": rate, "predicted_normal_lag_deg": lag,
                        "predicted_friction_tilt_deg": tilt, "predicted_normal_error_deg": predicted})  # fmt: skip
            # the amplitude at which the error reaches the line (kappa v grows about as A: bisect)
            lo, hi = 0.0, 0.05
            target = math.radians(math.sqrt(max(NORMAL_LAG_LINE_DEG**2 - tilt**2, 0.0))) * wc
            for _ in range(40):
                mid = (lo + hi) / 2
                lo, hi = (mid, hi) if _turn_rate_rms(sim, mid, plan) < target else (lo, mid)
            row["predicted_line_amplitude_m"] = (lo + hi) / 2
            per = lines.setdefault(p.values.get(SCENARIO_AXIS), {})
            per.setdefault(p.values.get("surface.wavelength_m"), (lo + hi) / 2)
            _measured(_row(rows, p.index), "rms_normal_used_error_deg", row, pairs, predicted, _label(p))
        table.append(row)

    def overlay(where: dict | None) -> dict[str, Any]:
        return {"axis": "surface.amplitude_m", "lines": {label: where} if where else {}}

    per = {name: overlay(w) for name, w in lines.items() if name is not None}
    scatter = ("normal error against the predicted lag (and friction tilt)",
               "predicted RMS: kappa v / w_c (and the joints' friction tilt) [deg]",
               "measured RMS normal-used error [deg]", pairs)  # fmt: skip
    return Theory(table, overlay(lines.get(None)) if not per else None, ("rms_normal_used_error_deg",),
                  [scatter] if pairs else [], overlays=per)  # fmt: skip


def force_loop(study: Study, rows: list[dict]) -> Theory:
    """Each law's force loop along the normal as a linear sampled model (mjforce.study.force_loop):
    per point the predicted -3 dB bandwidth (up to the chirp's top frequency) and stability, per
    scenario the bandwidth's curve against the stiffness and the stability boundaries in range."""
    from mjforce.scenario.build import build
    from mjforce.study import force_loop as fl
    from mjforce.study.study import SCENARIO_AXIS

    table, pairs, curves, ks, zetas = [], [], {}, set(), set()
    for p in study.points:
        sim = build(p.scenario)
        K = p.scenario["surface.stiffness_N_per_m"]
        top = float(p.scenario["force.chirp_f1_Hz"])
        post = fl.posture(sim)
        zeta = float(p.scenario["surface.damping_ratio"])
        row: dict[str, Any] = {"point": p.index, "case": _label(p), "stiffness_N_per_m": K,
                               "effective_mass_kg": post.mass_kg}  # fmt: skip
        if K is not None:
            ks.add(float(K))
            A, B, C = fl.loop(post, float(K), zeta)
            bw = fl.bandwidth_Hz(A, B, C, post.dt_s, top)
            row.update({"damping_ratio": zeta, "predicted_stable": fl.stable(A), "predicted_bandwidth_Hz": bw,
                        "predicted_bandwidth_above_sweep": bw is None and fl.stable(A)})  # fmt: skip
            got = _row(rows, p.index)
            if got is not None:
                row["simulated_bandwidth_Hz"] = got.get("force_bandwidth_Hz")
                row["simulated_contact_lost_s"] = got.get("contact_lost_s")
                if isinstance(bw, float) and isinstance(got.get("force_bandwidth_Hz"), float):
                    pairs.append((bw, got["force_bandwidth_Hz"], _label(p)))
        table.append(row)
        zetas.add(zeta)
        curves.setdefault((p.values.get(SCENARIO_AXIS), zeta), (post, top))
    xs = np.geomspace(min(ks), max(ks), 80) if ks else np.zeros(0)
    per: dict[Any, dict[str, Any]] = {}
    for (name, zeta), (post, top) in curves.items():
        ys = np.array([np.nan if (b := fl.bandwidth_Hz(*fl.loop(post, k, zeta), post.dt_s, top)) is None else b
                       for k in xs])  # fmt: skip
        entry = per.setdefault(name, {"axis": "surface.stiffness_N_per_m", "lines": {}, "curves": {}})
        entry["curves"].setdefault("force_bandwidth_Hz", {})[f"predicted (linear model), zeta = {zeta:g}"] = (xs, ys)
        band = fl.unstable_band_N_m(post, zeta)
        if band is not None and band[0] <= max(ks):
            at = zeta if len(zetas) > 1 else None
            entry["lines"].setdefault("predicted unstable from", {})[at] = band[0]
            if band[1] <= max(ks):
                entry["lines"].setdefault("predicted stable again from", {})[at] = band[1]
    scatter = ("force-loop bandwidth against the linear model's", "predicted -3 dB bandwidth [Hz]",
               "measured -3 dB bandwidth [Hz]", pairs)  # fmt: skip
    only = per.pop(None, None)
    return Theory(table, only, ("force_bandwidth_Hz",), [scatter] if pairs else [], overlays=per)


def elastic_joint(study: Study, rows: list[dict]) -> Theory:
    from mjforce.study.elastic_loop import study_theory

    table, overlays = study_theory(study, rows)
    return Theory(table, overlays=overlays)


def gpi_stability(study: Study, rows: list[dict]) -> Theory:
    from mjforce.study.stability import study_theory

    table, overlay = study_theory(study, rows)
    return Theory(table, overlay)


THEORIES = {
    "gpi-stability": gpi_stability,
    "contact-lift": contact_lift,
    "model-error": model_error_bias,
    "surface-error": surface_error_floor,
    "stiffness": stiffness,
    "normal-lag": normal_lag,
    "force-loop": force_loop,
    "elastic-joint": elastic_joint,
}


def run(study: Study, rows: list[dict]) -> Theory:
    """The study's theory (its ``theory`` key) for these results."""
    return THEORIES[study.theory](study, rows)


def summary(name: str, theory: Theory) -> str:
    """theory.csv in a few lines."""
    if name == "gpi-stability":
        from mjforce.study import stability

        return stability.summary(theory.table)
    lines = [f"theory ({name}) against the points:"]
    for row in theory.table:
        said = [f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()
                if k.startswith(("predicted", "simulated"))]  # fmt: skip
        lines.append(f"  {row['case']}: " + ", ".join(said))
    return "\n".join(lines)
