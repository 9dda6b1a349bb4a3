"""Issue 32: whole tasks on surfaces no scheme knows: the freeform surfaces (a wave, a height
field) and MuJoCo's proxy of them, the approach, contact, slide and retract, the normal
estimators, the transition's figures, the built-ins against their targets, and the normal's
lag against its theory."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from helpers import assert_three_same, three_paths

import mjforce
from mjforce.compiled import signals as S
from mjforce.compiled.signals import Layout
from mjforce.engine import normals
from mjforce.scenario.build import build
from mjforce.scenario.scenario import load
from mjforce.world import contact
from mjforce.world.freeform import HeightField, Wave
from mjforce.world.task import at_speed

WAVE2 = ["surface.amplitude_m=0.003", "surface.wavelength_m=0.05"]  # the issue's other wave
#: the issue's targets for a whole task (N, s, m, degrees)
TARGETS = {"settle_time_s": 0.2, "rms_force_error_N": 2.0, "rms_tangential_position_error_m": 1e-3}


# -- the surfaces -------------------------------------------------------------------------------


def test_the_wave_s_closest_point_is_on_it_and_its_normal_points_back_at_the_point() -> None:
    w = Wave(0.06, 0.005, 0.08)
    rng = np.random.default_rng(1)
    for p in np.column_stack([rng.uniform(0.3, 0.5, 50), 0.06 + rng.uniform(-0.012, 0.012, 50)]):
        c, n, dist = w.closest_point(p), w.normal(p), w.distance(p)
        assert c[1] == pytest.approx(0.06 + 0.005 * math.sin(2 * math.pi * c[0] / 0.08), abs=1e-12)
        slope = 0.005 * 2 * math.pi / 0.08 * math.cos(2 * math.pi * c[0] / 0.08)
        np.testing.assert_allclose(n, np.array([-slope, 1.0]) / math.hypot(slope, 1.0), atol=1e-12)
        np.testing.assert_allclose(p - c, dist * n, atol=1e-10)  # the nearest point: p - c along n


def test_the_height_field_reproduces_a_plane_and_a_smooth_bump_with_a_continuous_normal() -> None:
    xs, ys = np.linspace(0.0, 0.3, 31), np.linspace(-0.1, 0.1, 21)
    X, Y = np.meshgrid(xs, ys)
    plane = HeightField(0.02 * X - 0.01 * Y, (0.0, 0.3, -0.1, 0.1), 0.5)
    n = np.array([-0.02, 0.01, 1.0]) / np.linalg.norm([-0.02, 0.01, 1.0])
    for p in ([0.123, 0.031, 0.52], [0.2, -0.05, 0.49]):  # Catmull-Rom is exact on a plane
        np.testing.assert_allclose(plane.normal(np.array(p)), n, atol=1e-12)
    bump = HeightField(0.004 * np.exp(-((X - 0.15) ** 2 + Y**2) / 0.03**2), (0.0, 0.3, -0.1, 0.1), 0.0)
    # across a cell's edge (x = 0.15 m is a node line) the normal does not jump
    a, b = bump.normal(np.array([0.15 - 1e-9, 0.02, 0.01])), bump.normal(np.array([0.15 + 1e-9, 0.02, 0.01]))
    assert np.linalg.norm(a - b) < 1e-7
    # against the analytic bump between nodes, to the interpolation's order (h^4 terms)
    p = np.array([0.1437, 0.0271, 0.0])
    z = 0.004 * math.exp(-((p[0] - 0.15) ** 2 + p[1] ** 2) / 0.03**2)
    assert bump.height(p[None, :2])[0] == pytest.approx(z, abs=5e-5)


def test_a_wave_too_curved_for_the_tip_is_refused() -> None:
    w = Wave(0.06, 0.005, 0.08)
    assert w.min_concave_radius() == pytest.approx(1 / (0.005 * (2 * math.pi / 0.08) ** 2))
    with pytest.raises(mjforce.InputError, match=r"surface\.amplitude_m: .*two points"):
        build(load("wave-levant", ["surface.amplitude_m=0.01", "surface.wavelength_m=0.03"]))


def test_mujoco_s_proxy_gives_the_true_distance_and_normal_under_the_tip() -> None:
    """The proxy box (mjforce.world.freeform), placed as the loop places it, against the wave's own
    geometry: MuJoCo's one contact at the true distance and along the true normal."""
    from mjforce.world.freeform import place

    sim = build(load("wave-levant"))
    robot, m = sim.robot, sim.robot.mj
    d = mujoco.MjData(m)
    surface = robot.surface
    for x0 in (0.33, 0.35, 0.37, 0.41, 0.44):  # on the wave's flanks, crests and hollows, 0.1 mm in
        c = surface.closest_point(np.array([x0, 0.06]))
        d.qpos[:] = sim.task.ik.position(c - 1e-4 * surface.normal(c))
        place(m, d, surface, robot.tip_site, robot.tip_radius)
        mujoco.mj_forward(m, d)
        x = d.site_xpos[robot.tip_site][:2].copy()
        assert d.ncon == 1
        assert d.contact[0].dist == pytest.approx(surface.distance(x), abs=1e-9)
        assert d.contact[0].dist == pytest.approx(-1e-4, abs=1e-9)
        frame = d.contact[0].frame[:3]
        assert abs(abs(float(frame[:2] @ surface.normal(x))) - 1.0) < 1e-9


# -- bad input -----------------------------------------------------------------------------------


def _heightfield_file(tmp_path: Path, heights: object, allow_pickle: bool = False) -> Path:
    f = tmp_path / "h.npy"
    np.save(f, heights, allow_pickle=allow_pickle)
    src = Path(mjforce.__file__).parent / "scenario" / "built_in" / "ur5-freeform-levant.toml"
    text = src.read_text().replace('file = "bumps-a.npy"', f'file = "{f}"')
    out = tmp_path / "s.toml"
    out.write_text(text)
    return out


@pytest.mark.parametrize(
    ("heights", "message"),
    [
        (np.zeros(5), r"surface\.file: a 2-D array"),
        (np.full((6, 6), np.nan), r"surface\.file: every height must be a finite"),
        (np.array([{"code": 1}], dtype=object), r"surface\.file: not a numpy array of heights"),
    ],
)
def test_a_bad_height_field_is_refused_in_one_line_naming_the_file_and_key(tmp_path, heights, message) -> None:
    path = _heightfield_file(tmp_path, heights, allow_pickle=True)
    with pytest.raises(mjforce.InputError, match=message) as e:
        build(load(str(path)))
    assert str(path) in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize(
    ("name", "sets", "message"),
    [
        ("ur5-freeform-levant", ['surface.file="nowhere.npy"'], r"surface\.file: .*not found"),
        ("ur5-freeform-levant", ["surface.extent_m=[0.6, 0.3, 0.0, 0.2]"], r"surface\.extent_m: "),
        ("wave-levant", ['surface.kind="heightfield"', 'surface.file="x.npy"', "surface.extent_m=[0, 1, 0, 1]"],
         r"surface\.level_m: only for surface\.kind 'wave', not 'heightfield'"),  # the file's wave keys, first
        ("paper-levant", ['surface.kind="heightfield"', 'surface.file="x.npy"', "surface.extent_m=[0, 1, 0, 1]"],
         r"surface\.kind: the MJCF model carries its circle, or a wave"),
        ("wave-levant", ["surface_error.offset_m=0.001"], r"surface_error\.offset_m: a freeform surface"),
        ("wave-levant", ["surface.file=\"x.npy\""], r"surface\.file: only for surface\.kind 'heightfield'"),
        ("free-motion", ["task.approach_m=0.01"], r"task\.approach_m: only for a task on"),
        # keys where they mean nothing (the robustness test's hypothesis found the first)
        ("paper-levant", ["surface.extent_m=[-1.0, 0.0]"], r"surface\.extent_m: give \[x_min"),
        ("paper-levant", ["surface.level_m=0.1"], r"surface\.level_m: only for surface\.kind 'wave'"),
        ("paper-levant", ["task.force_ramp_s=0.2"], r"task\.force_ramp_s: only for a whole task"),
        ("ur5-plane-levant", ["targets.settle_time_s=0.3"], r"targets\.settle_time_s: only for a whole task"),
    ],
)  # fmt: skip
def test_a_bad_freeform_key_is_refused_naming_it(name: str, sets: list[str], message: str) -> None:
    with pytest.raises(mjforce.InputError, match=message):
        build(load(name, sets))


# -- the plan -------------------------------------------------------------------------------------


def test_the_approach_law_runs_at_the_set_speed_between_smooth_blends() -> None:
    t = np.linspace(-0.1, 1.3, 14001)
    s, sd, sdd = at_speed(t, 0.02, 0.02, 0.1)  # 2 cm at 2 cm/s: 1 s, and the blend's 0.1 s
    assert s[0] == 0.0 and s[-1] == pytest.approx(0.02, abs=1e-15)
    assert sd[(t > 0.1) & (t < 1.0)] == pytest.approx(0.02)
    np.testing.assert_allclose(np.gradient(s, t), sd, atol=2e-5)  # its own derivative
    np.testing.assert_allclose(np.gradient(sd, t), sdd, atol=2e-3)
    assert np.max(np.abs(np.diff(sdd))) < 1e-3  # the acceleration continuous: no step


def test_the_plan_never_reads_the_true_surface() -> None:
    """The whole task's references are the same whatever the freeform under them is."""
    a = build(load("wave-levant")).task.table(np.linspace(0, 12, 121))
    b = build(load("wave-levant", WAVE2)).task.table(np.linspace(0, 12, 121))
    for f in ("qd", "qd_dot", "xd", "force_N"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


# -- the normal estimators --------------------------------------------------------------------------


def _estimator_bus(n_true: np.ndarray, v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lay = Layout(2, 2)
    bus = lay.new()
    L = lay.offsets
    bus[lay.offsets[S.J] : lay.offsets[S.J] + 4] = np.eye(2).ravel()  # the tip's velocity is qdot
    bus[L[S.QDOT_HAT] : L[S.QDOT_HAT] + 2] = v
    bus[L[S.QD_DOT] : L[S.QD_DOT] + 2] = v  # moving as planned
    bus[L[S.F_MEAS_VEC] : L[S.F_MEAS_VEC] + 2] = f
    return bus, L


@pytest.mark.parametrize("mode", [normals.FORCE, normals.FUSED])
def test_the_force_estimate_takes_the_friction_along_the_motion_out(mode: float) -> None:
    n = np.array([-math.sin(0.3), math.cos(0.3)])
    t = np.array([n[1], -n[0]])
    bus, L = _estimator_bus(n, 0.02 * t, 20.0 * n - 0.3 * 20.0 * t)  # sliding along t, friction against it
    p = normals.params(mode, 10.0, 2e-3, 1e-3)
    state = np.concatenate([[0.0, 1.0], [0.0]])
    out = np.zeros(2)
    for _ in range(3000):
        normals.estimate(bus, L, p, state, True, out)
    np.testing.assert_allclose(out, n, atol=1e-9)


def test_a_normal_estimate_lags_a_turning_normal_as_its_filter_predicts() -> None:
    """A normal turning at w rad/s, followed by the force estimate through its first-order filter of
    bandwidth b: the lag settles at w / (2 pi b) rad (the normal-lag theory's premise)."""
    w, b, dt = 0.5, 3.0, 1e-3
    p = normals.params(normals.FORCE, b, 2e-3, dt)
    state, out = np.array([0.0, 1.0, 0.0]), np.zeros(2)
    for k in range(6000):
        a = w * k * dt
        n = np.array([-math.sin(a), math.cos(a)])
        bus, L = _estimator_bus(n, np.zeros(2), 20.0 * n)  # at rest: the force as it is
        normals.estimate(bus, L, p, state, True, out)
    lag = a - math.atan2(-out[0], out[1])
    assert lag == pytest.approx(w / (2 * math.pi * b), rel=0.02)


def test_a_slip_at_several_times_the_plan_s_speed_is_not_trusted() -> None:
    """In a stick-slip the slips run at several times the plan's slow speed, their velocity tilted
    by the contact's pressing in and lifting out: outside half the plan's speed the estimate holds."""
    n0 = np.array([0.0, 1.0])
    tilted = np.array([math.sin(0.2), math.cos(0.2)])
    for ratio, moved in ((2.5, False), (1.2, True)):
        bus, L = _estimator_bus(n0, 0.004 * np.array([tilted[1], -tilted[0]]), 20.0 * n0)  # v tilted 11 degrees
        bus[L[S.QD_DOT] : L[S.QD_DOT] + 2] = np.array([0.004 / ratio, 0.0])  # the plan's speed
        state, out = np.array([0.0, 1.0, 1.0]), np.zeros(2)  # the tip has slid before
        for _ in range(500):
            normals.estimate(bus, L, normals.params(normals.FORCE, 10.0, 2e-3, 1e-3), state, True, out)
        assert (np.degrees(np.arccos(out @ n0)) > 10.0) == moved


# -- whole tasks: the loop ------------------------------------------------------------------------------


SHORT_TASK = ["task.tf_s=0.5", "simulation.duration_s=2.4"]  # approach, contact, a short slide, retract


@pytest.mark.parametrize("name", ["wave-levant", "wave-gpi", "ur5-freeform-levant"])
def test_a_whole_task_runs_the_same_on_the_three_paths(name: str) -> None:
    a, b, c = three_paths(name, SHORT_TASK)
    assert a.status == "ok"
    assert list(np.unique(a.series["task_phase"])) == [0.0, 1.0, 2.0]  # every phase reached
    assert_three_same(a, b, c)


def test_the_phases_follow_the_contact_and_the_plan() -> None:
    r = build(load("wave-levant", [*SHORT_TASK, 'estimator.name="truth"'])).run()
    s, m = r.series, r.metrics
    t, phase = s["t_s"], s["task_phase"]
    # contact where the plan meets the wave: at x = 0.32 m it is at the nominal line, reached after
    # the approach's 1 cm at 2 cm/s and half its blend (0.55 s), less the tip's lag
    assert m["contact_made_s"] == pytest.approx(0.55, abs=0.01)
    detected = t[np.argmax(phase == 1.0)]
    assert 0.0 <= detected - m["contact_made_s"] < 0.02  # the force over 2 N within a few steps
    assert np.all(s["force_d_N"][phase == 0.0] == 0.0) and np.all(s["force_d_N"][phase == 2.0] == 0.0)
    task = build(load("wave-levant", SHORT_TASK)).task
    assert t[np.argmax(phase == 2.0)] == pytest.approx(task.t_retract, abs=1.5e-3)
    assert not s["in_contact"][-1]  # it left: 1 cm off at the end
    # 1 cm up along the plan's normal, off a surface tilted by 21 degrees there: 9.3 mm away
    assert s["surface_distance_m"][-1] == pytest.approx(
        0.01 * math.cos(math.atan(0.005 * 2 * math.pi / 0.08)), abs=5e-4
    )
    assert m["contact_losses"] == 0


def test_an_impact_on_a_compliant_tool_peaks_as_the_spring_predicts() -> None:
    """A critically damped spring k met at speed v by an effective mass m pushes back at most
    2 v sqrt(m k) (at first touch, before the controller acts); a small desired force (5 N)
    leaves the spike alone at the top."""
    sc = load("wave-levant", [*SHORT_TASK, 'estimator.name="truth"', "force.value_N=5.0"])
    sim = build(sc)
    r = sim.run()
    q = sim.task.reference(sim.task.t_slide).qd
    x = sim.robot.dynamics.tip_position(q)[:2]
    m_eff = 1.0 / contact.normal_inv_mass(sim.robot.mj, q, sim.robot.tip_site, sim.surface.normal(x))
    predicted = 2 * 0.02 * math.sqrt(m_eff * 1e5)
    assert r.metrics["impact_peak_force_N"] == pytest.approx(predicted, rel=0.15)


def test_the_ur5_s_spare_joints_keep_the_approach_s_reference_at_first_touch() -> None:
    """The held reference's joints the tip leaves to spare take the approach's (mjforce.engine.phases):
    the reference's step at the detection moves the tip (J's row space), not the tool's
    orientation; J^+ n_p delta alone stepped a wrist joint by 4 mrad, and with the true velocity the
    impact peaked at 37 N against 21 N."""
    sim = build(load("ur5-freeform-levant", ['estimator.name="truth"', "simulation.duration_s=0.8"]))
    r = sim.run()
    s = r.series
    k = int(np.argmax(s["task_phase"] == 1.0))
    J = sim.robot.dynamics.tip_jacobian(s["q_meas_rad"][k])[:3]

    def spare(dq: np.ndarray) -> float:
        return float(np.abs(dq - np.linalg.pinv(J) @ (J @ dq)).max())

    approach = sim.task.reference(float(s["t_s"][k])).qd  # the plan's at the detection
    held = sim.task.reference(sim.task.t_slide).qd  # the slide's start, 1.3 mm below the surface here
    assert spare(held - approach) > 2e-3
    assert spare(s["qd_rad"][k] - approach) < 1e-9
    assert r.metrics["impact_peak_force_N"] < 1.15 * 20.0


def test_on_the_rigid_contact_the_impact_is_the_contact_s_own(tmp_path: Path) -> None:
    """The rigid contact (time constant 0.2 ms, damping ratio 1) stops the tip within a few physics
    steps: 2 v m / tau, whatever the controller does in the next control period."""
    src = Path(mjforce.__file__).parent / "scenario" / "built_in" / "wave-levant.toml"
    rigid = tmp_path / "rigid.toml"
    rigid.write_text("\n".join(ln for ln in src.read_text().splitlines() if not ln.startswith("stiffness_N_per_m")))
    sim = build(load(str(rigid), [*SHORT_TASK, 'estimator.name="truth"']))
    r = sim.run()
    q = sim.task.reference(sim.task.t_slide).qd
    x = sim.robot.dynamics.tip_position(q)[:2]
    m_eff = 1.0 / contact.normal_inv_mass(sim.robot.mj, q, sim.robot.tip_site, sim.surface.normal(x))
    assert r.metrics["impact_peak_force_N"] == pytest.approx(2 * 0.02 * m_eff / 2e-4, rel=0.1)
    assert r.metrics["impact_peak_force_N"] > 1.5 * 20.0  # the issue's bound is out of reach here


# -- the built-ins against the issue's targets -------------------------------------------------------


def _meets(m: dict, normal_deg: float) -> list[str]:
    missed = [f"{k} {m[k]:.4g} > {v:g}" for k, v in TARGETS.items() if not m[k] <= v]
    if m["contact_made_s"] is None or m["contact_losses"] != 0:
        missed.append(f"contact made {m['contact_made_s']}, losses {m['contact_losses']}")
    if not m["impact_peak_force_N"] <= 1.5 * 20.0:
        missed.append(f"impact peak {m['impact_peak_force_N']:.4g} N > 30 N")
    if not m["rms_normal_used_error_deg"] <= normal_deg:
        missed.append(f"normal {m['rms_normal_used_error_deg']:.4g} deg > {normal_deg:g}")
    return missed


OTHER_FIELD = ['surface.file="bumps-b.npy"']
CASES = [("wave-gpi", "its own", [], 2.0), ("wave-gpi", "other wave", WAVE2, 2.0),
         ("wave-levant", "its own", [], 2.0), ("wave-levant", "other wave", WAVE2, 2.0),
         ("wave-gpi-friction", "its own", [], 3.0), ("wave-gpi-friction", "other wave", WAVE2, 3.0),
         ("wave-levant-friction", "its own", [], 3.0), ("wave-levant-friction", "other wave", WAVE2, 3.0),
         ("ur5-freeform-gpi", "its own", [], 2.0), ("ur5-freeform-gpi", "other field", OTHER_FIELD, 2.0),
         ("ur5-freeform-levant", "its own", [], 2.0), ("ur5-freeform-levant", "other field", OTHER_FIELD, 2.0),
         ("ur5-freeform-gpi-friction", "its own", [], 3.0),
         ("ur5-freeform-gpi-friction", "other field", OTHER_FIELD, 3.0),
         ("ur5-freeform-levant-friction", "its own", [], 3.0),
         ("ur5-freeform-levant-friction", "other field", OTHER_FIELD, 3.0)]  # fmt: skip


@pytest.mark.parametrize(("name", "case", "sets", "normal_deg"), CASES)
def test_a_built_in_whole_task_meets_the_issue_s_targets(name: str, case: str, sets: list[str], normal_deg: float):
    r = build(load(name, sets)).run()
    assert r.status == "ok"
    assert _meets(r.metrics, normal_deg) == []


def _angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def test_gpi_s_friction_option_keeps_its_gradient_through_the_first_touch() -> None:
    """estimators/gpi.py, transition_aware: without it the approach's chord, remembered by the
    low-pass after the tip has stopped on the wave, counts as a slide, the first force loses its
    part along the approach and eq. (20) swings across (63 degrees); with it the gradient never
    turns further from the truth than the plan's normal it started from (21.4 degrees), and the
    force settles within the issue's 0.2 s."""
    worst = {}
    for aware in (True, False):
        r = build(load("wave-gpi-friction", [f"estimator.params.transition_aware={str(aware).lower()}"])).run()
        s, m = r.series, r.metrics
        press = (s["task_phase"] == 1) & (s["t_s"] < m["contact_made_s"] + 0.3)
        start = _angles_deg(s["normal_used"], s["normal"])[np.argmax(s["in_contact"] > 0)]
        turned = float(_angles_deg(s["normal_used"][press], s["normal"][press]).max())
        worst[aware] = (turned, m["settle_time_s"], start)
    (with_it, settle, start), (without, settle_without, _) = worst[True], worst[False]
    assert 21.0 < start < 22.0  # the plan's normal against the wave's at the first touch
    assert with_it <= start + 0.1 and settle < 0.2
    assert without > 45.0 and settle_without > 0.2


#: cases no built-in was tuned on: other friction, other approach speeds, a quantising encoder
UNTUNED = [["surface.friction=0.3"], ["surface.friction=0.1"], ["task.approach_speed_m_s=0.01"],
           ["sensors.encoder_counts_per_rev=262144"], ["sensors.position_noise_rad=2e-6"]]  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("name", ["wave-gpi-friction", "ur5-freeform-gpi-friction"])
@pytest.mark.parametrize("sets", UNTUNED, ids=lambda sets: sets[0])
def test_gpi_with_friction_meets_the_targets_where_it_was_not_tuned(name: str, sets: list[str]) -> None:
    r = build(load(name, sets)).run()
    assert r.status == "ok"
    assert _meets(r.metrics, 3.0) == []


def test_the_levant_scheme_s_normal_error_is_its_filter_s_lag() -> None:
    """The surface-waviness study's theory on two of its points (mjforce.study.theories, normal-lag):
    the Levant scheme's normal error against kappa v / (2 pi b), at b = 3 Hz (at the built-in's 10
    Hz the lag is a third of its 0.4-0.6 degrees)."""
    from mjforce.study.theories import _turn_rate_rms, normal_bandwidth_rad_s

    for sets in (["surface.amplitude_m=0.005", "surface.wavelength_m=0.06"], WAVE2):
        sim = build(load("wave-levant", [*sets, "controller.normal_bandwidth_hz=3.0"]))  # where the lag dominates
        predicted = math.degrees(_turn_rate_rms(sim) / normal_bandwidth_rad_s(sim))
        measured = sim.run().metrics["rms_normal_used_error_deg"]
        assert measured == pytest.approx(predicted, rel=0.2)
