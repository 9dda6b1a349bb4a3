"""Issue 11: the compiled fast path against the Python reference path.

The kernels and the references sum in the same order (mjforce.compiled.linalg) and use
the same compiled solve, so the two paths agree to the last bit; the tests of both paths
hold them to 1e-9 relative, the issue's bound, per recorded series, and those of the three
paths (issue 23: the fast path through MuJoCo's bindings and in whole steps through its C
API) to the bit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from helpers import TOL, assert_same, assert_three_same, both_paths, three_paths

from mjforce.compiled import signals as S
from mjforce.compiled.kernel import jit
from mjforce.compiled.signals import Layout
from mjforce.estimators.levant import LevantDifferentiator, _levant_step
from mjforce.plugins import registry
from mjforce.plugins.controller import ControlInput, ControllerContext, Reference
from mjforce.plugins.estimator import EstimatorContext, GroundTruth, Measurement
from mjforce.scenario.build import build
from mjforce.scenario.scenario import built_in_names, load
from mjforce.world import tip_terms


@pytest.mark.parametrize("name", built_in_names())
def test_every_built_in_scenario_runs_the_same_on_the_three_paths(name: str) -> None:
    """The Python path, the fast path through MuJoCo's bindings, and whole steps through its C
    API (tests/helpers.py: assert_three_same)."""
    a, b, c = three_paths(name, ["simulation.duration_s=0.3"])
    assert a.status == "ok"
    assert_three_same(a, b, c)


def test_the_paper_rate_runs_the_same_on_the_three_paths() -> None:
    a, b, c = three_paths("paper-gpi", ["simulation.duration_s=0.15", "simulation.control_dt_s=1e-4"])
    assert_three_same(a, b, c)


def test_a_run_across_blocks_of_references_and_noise_runs_the_same_on_the_three_paths() -> None:
    """References and noise are drawn BLOCK control steps at a time: a new block, a new array,
    handed to the compiled stages (by their entry points on the fast path, by address to the
    whole steps, whose last before a new block is one Python looks at)."""
    from mjforce.engine.stages import BLOCK

    noisy = ['sensors.noise="gaussian"', "sensors.position_noise_rad=1e-6", "sensors.force_noise_N=0.05"]
    a, b, c = three_paths("paper-levant", ["simulation.duration_s=1.25", *noisy])
    assert len(a.series["t_s"]) * 10 > BLOCK  # recorded one step in ten: the run crossed a block
    assert_three_same(a, b, c)


REALISTIC = [
    "sensors.encoder_counts_per_rev=131072",
    'sensors.noise="gaussian"',
    "sensors.position_noise_rad=1e-6",
    "sensors.force_noise_N=0.05",
    "sensors.force_bias_N=0.2",
    "sensors.force_bandwidth_hz=300",
    "sensors.force_range_N=100",
    "sensors.force_resolution_N=0.01",
    "sensors.position_delay_steps=1",
    "sensors.force_delay_steps=1",
    "actuators.torque_limit_Nm=[30, 10]",
    "actuators.torque_resolution_Nm=0.001",
    "actuators.bandwidth_hz=300",
    "actuators.delay_steps=1",
]


@pytest.mark.parametrize("name", ["paper-levant-1khz", "gpi-lambda50-1khz"])
def test_every_sensor_and_actuator_effect_runs_the_same_on_the_three_paths(name: str) -> None:
    a, b, c = three_paths(name, ["simulation.duration_s=0.3", *REALISTIC])
    assert not np.array_equal(a.series["q_meas_rad"], a.series["q_rad"])
    assert not np.array_equal(a.series["tau_applied_Nm"], a.series["tau_Nm"])
    assert_three_same(a, b, c)


def test_divergence_is_the_same_on_the_three_paths() -> None:
    a, b, c = three_paths("paper-levant-1khz", ["simulation.duration_s=2", "controller.params.Kp=1e7"])
    assert a.status == "diverged" and "joint velocity" in a.reason
    assert_three_same(a, b, c)


def test_an_interruption_is_the_same_on_the_three_paths() -> None:
    def patch(sim):
        calls = iter(range(10**9))
        sim.stop_rule = lambda: next(calls) >= 3  # asked every 50 steps (the 4th: k = 150) on both paths

    a, b, c = three_paths("paper-gpi-1khz", ["simulation.duration_s=1"], patch)
    assert a.status == "interrupted" and a.t_end_s == pytest.approx(0.15)
    assert_three_same(a, b, c)


class Breaks(LevantDifferentiator):
    """A plugin that fails at t = 0.1 s, in its update and in its kernel."""

    def update(self, m: Measurement):
        if m.t >= 0.1 - 1e-12:
            raise ZeroDivisionError("the estimator broke")
        return super().update(m)

    def kernel(self):
        k = super().kernel()
        return type(k)(_broken_step, k.params, k.state, k.terms)


@jit
def _broken_step(bus, L, params, state):
    if bus[L[S.T]] >= 0.1 - 1e-12:
        raise ZeroDivisionError("the estimator broke")
    _levant_step(bus, L, params, state)


def test_a_failing_plugin_is_the_same_on_both_paths() -> None:
    def patch(sim):
        sim.estimator.__class__ = Breaks

    a, b = both_paths("paper-levant-1khz", ["simulation.duration_s=0.5"], patch)
    assert a.status == "failed" and "ZeroDivisionError" in a.reason and "the estimator broke" in a.reason
    assert len(a.series["t_s"]) == 100
    assert_same(a, b)


def test_a_replaced_update_takes_the_python_path() -> None:
    """A kernel is only used for the update it was written for."""
    sim = build(load("paper-levant", ["simulation.duration_s=0.05"]))
    sim.estimator.update = sim.estimator.update  # an instance attribute: someone replaced it
    assert sim.estimator.compiled() is None and not sim.run().fast_path

    class Tweaked(LevantDifferentiator):
        def update(self, m):
            return super().update(m)

    sim = build(load("paper-levant", ["simulation.duration_s=0.05"]))
    sim.estimator.__class__ = Tweaked
    assert not sim.run().fast_path
    with pytest.raises(ValueError, match="no compiled kernel"):
        s2 = build(load("paper-levant", ["simulation.duration_s=0.05", 'simulation.loop="fast"']))
        s2.estimator.__class__ = Tweaked
        s2.run()


# -- per kernel, on random inputs ----------------------------------------------------------------
ESTIMATORS = {
    "gpi": {"initial_normal": (-0.8, 0.6)},
    # epsilon_N at the random forces' scale: the restart, the slide and the stick each a third of the steps
    "gpi[transitions]": {
        "initial_normal": (-0.8, 0.6),
        "friction_aware": True,
        "transition_aware": True,
        "epsilon_N": 20.0,
    },
    "levant": {"lipschitz": 5.0},
    "finite-difference": {},
    "dirty-derivative": {"cutoff_hz": 30.0},
    "truth": {},
    "kalman": {"spectral_density": 100.0, "position_std_rad": 1e-5},
    "levant-filtering": {"order": 2, "filtering_order": 2, "lipschitz": 5.0},
    "levant-implicit": {"order": 3, "filtering_order": 1, "lipschitz": 50.0},
    "momentum": {"gain": 30.0, "initial_normal": (-0.8, 0.6)},
    "levant[current]": {"lipschitz": 5.0, "sample": "current"},
    "levant-filtering[current]": {"order": 2, "filtering_order": 2, "lipschitz": 5.0, "sample": "current"},
}


def _bus(lay: Layout, rng: np.random.Generator, t: float, dyn) -> np.ndarray:
    """A step vector with random truth, measurements, references and the model terms at q_meas
    (Pinocchio's, and the kinematics a task-space law reads)."""
    d = lay.d
    b = lay.new()
    for sig in (
        S.Q,
        S.QDOT,
        S.X,
        S.NORMAL,
        S.Q_MEAS,
        S.QD,
        S.QD_DOT,
        S.QD_DDOT,
        S.XD,
        S.NORMAL_USED,
        S.TAU_PREV,
        S.QDOT_HAT,
        S.QDOT_GIVEN,
    ):
        lay.view(b, sig)[:] = rng.uniform(-1, 1, lay.sizes[sig])
    lay.view(b, S.NORMAL_USED)[:] /= np.linalg.norm(lay.view(b, S.NORMAL_USED))
    lay.view(b, S.NORMAL)[:] /= np.linalg.norm(lay.view(b, S.NORMAL))  # the truth's normal is a unit one
    b[lay.offsets[S.T]] = t
    b[lay.offsets[S.F]] = b[lay.offsets[S.F_MEAS]] = b[lay.offsets[S.F_USED]] = rng.uniform(5, 50)
    b[lay.offsets[S.F_D]] = rng.uniform(5, 50)
    b[lay.offsets[S.IN_CONTACT]] = 1.0
    q = lay.view(b, S.Q_MEAS)
    lay.view(b, S.H)[:] = dyn.mass_matrix(q).ravel()
    lay.view(b, S.J)[:] = dyn.tip_jacobian(q)[:d].ravel()
    lay.view(b, S.G)[:] = dyn.gravity(q)
    lay.view(b, S.TIP)[:] = dyn.tip_position(q)[:d]
    lay.view(b, S.KIN)[:] = tip_terms.kinematics(dyn, q)  # what a task-space law assembles its own from
    return b


@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_each_estimator_kernel_matches_its_update_on_random_inputs(name: str, paper) -> None:
    dyn, dt = paper.dynamics, 1e-3
    cls = registry.load(registry.ESTIMATORS, name.split("[")[0])
    ref = cls(cls.Config(**ESTIMATORS[name]), EstimatorContext(dyn, dt, 2))
    kern = cls(cls.Config(**ESTIMATORS[name]), EstimatorContext(dyn, dt, 2)).kernel()
    lay, rng = Layout(2, 2), np.random.default_rng(7)
    ref.reset()
    b = None
    for k in range(200):
        t = k * dt
        new = _bus(lay, rng, t, dyn)
        if b is not None:  # what the loop keeps from the last step: the bias at the estimator's velocity
            new[lay.offsets[S.BIAS] : lay.offsets[S.BIAS] + 2] = dyn.bias(lay.view(b, S.Q_MEAS), lay.view(b, S.V_MODEL))
        b = new
        truth = GroundTruth(lay.view(b, S.QDOT).copy(), float(b[lay.offsets[S.F]]), lay.view(b, S.NORMAL).copy(), True)
        m = Measurement(
            t,
            lay.view(b, S.Q_MEAS).copy(),
            lay.view(b, S.TAU_PREV).copy(),
            float(b[lay.offsets[S.F_MEAS]]),
            truth,
            lay.view(b, S.QDOT_GIVEN).copy(),  # read only by an observer (momentum)
        )
        est = ref.update(m)
        kern.step(b, lay.offsets, kern.params, kern.state)
        np.testing.assert_allclose(lay.view(b, S.QDOT_HAT), est.qdot, rtol=TOL, atol=0)
        f_hat = b[lay.offsets[S.F_HAT]]
        assert math.isnan(f_hat) if est.force_N is None else f_hat == pytest.approx(est.force_N, rel=TOL)
        if est.normal is not None:
            np.testing.assert_allclose(lay.view(b, S.NORMAL_HAT), est.normal, rtol=TOL, atol=1e-15)
        if est.force_vector is not None:  # the vector the force is the norm of (eq. 19)
            np.testing.assert_allclose(lay.view(b, S.F_HAT_VEC), est.force_vector, rtol=TOL, atol=1e-12)
            assert np.linalg.norm(est.force_vector) == pytest.approx(est.force_N, rel=1e-12, abs=1e-12)
        else:
            assert np.all(np.isnan(lay.view(b, S.F_HAT_VEC)))


@pytest.mark.parametrize("name", sorted(registry.names(registry.CONTROLLERS)))
def test_each_controller_kernel_matches_its_update_on_random_inputs(name: str, paper) -> None:
    dyn, dt = paper.dynamics, 1e-3
    cls = registry.load(registry.CONTROLLERS, name)
    ref = cls(cls.Config(), ControllerContext(dyn, dt, 2))
    kern = cls(cls.Config(), ControllerContext(dyn, dt, 2)).kernel()
    lay, rng = Layout(2, 2), np.random.default_rng(8)
    ref.reset()
    for k in range(200):
        b = _bus(lay, rng, k * dt, dyn)
        v = lambda s, b=b: lay.view(b, s).copy()  # noqa: E731
        r = Reference(v(S.QD), v(S.QD_DOT), v(S.QD_DDOT), v(S.XD), float(b[lay.offsets[S.F_D]]))
        tau = ref.update(
            ControlInput(k * dt, v(S.Q_MEAS), v(S.QDOT_HAT), float(b[lay.offsets[S.F_USED]]), v(S.NORMAL_USED), r)
        )
        kern.step(b, lay.offsets, kern.params, kern.state)
        np.testing.assert_allclose(lay.view(b, S.TAU), tau, rtol=TOL, atol=1e-12)


def test_the_streamed_metrics_equal_those_of_the_recorded_series() -> None:
    """With every step recorded, the metrics summed in the loop equal metrics.compute on the series."""
    from mjforce.engine.metrics import compute

    sim = build(load("paper-gpi", ["simulation.duration_s=1.5", "simulation.record_every=1"]))
    r = sim.run()
    m = compute(r.series, 1.0, 1e-4)
    for key, v in m.items():
        w = r.metrics[key]
        if isinstance(v, list):
            np.testing.assert_allclose(w, v, rtol=1e-9)
        elif isinstance(v, float):
            assert w == pytest.approx(v, rel=1e-9, abs=1e-15), key


@pytest.mark.parametrize("name", ["paper-levant-1khz", "realistic-gpi"])
def test_the_contact_sensor_and_the_contact_list_give_the_same_run(name: str, monkeypatch) -> None:
    """Where MuJoCo's contact sensor would miss contacts the sense stage searches the contact
    list instead; both give the same run, bit for bit."""
    import mjforce.engine.stages

    overrides = ["simulation.duration_s=0.5"]
    fast = build(load(name, overrides)).run()
    monkeypatch.setattr(mjforce.engine.stages, "sensor_reads_pair", lambda *a: False)
    sim = build(load(name, overrides))
    listed = sim.run()
    assert fast.status == listed.status == "ok"
    for key in fast.series:
        assert np.array_equal(fast.series[key], listed.series[key], equal_nan=True), key


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("paper-gpi", []),
        ("paper-levant-1khz", []),
        ("realistic-gpi", []),
        ("free-motion", []),
        ("ur5-sphere-gpi", []),
    ],
)
def test_the_fused_step_is_the_split_one(name: str, overrides: list[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """Two built-in kernels run the estimator to the record as one compiled call; a kernel not
    in mjforce.engine.dispatch (a third party's) runs them one call each. The same bits either way."""
    from mjforce.engine import dispatch
    from mjforce.engine.stages import FUSED

    runs = {}
    for label in ("fused", "split"):
        if label == "split":
            monkeypatch.setattr(dispatch, "number", lambda step: dispatch.NOT_LISTED)
        sim = build(load(name, ["simulation.duration_s=0.3", *overrides]))
        profile: dict[str, float] = {}
        runs[label] = sim.run(profile=profile)
        assert (FUSED in profile) == (label == "fused")
        assert "estimator" in profile or label == "fused"
    a, b = runs["fused"], runs["split"]
    assert a.fast_path and b.fast_path and a.status == b.status == "ok"
    for key in a.series:
        assert np.array_equal(a.series[key], b.series[key], equal_nan=True), key
    assert a.metrics == b.metrics


_NOTHING_COMPILED_IN_THE_LOOP = """
import json
import sys
from numba.core.dispatcher import Dispatcher
from mjforce.engine import dispatch
from mjforce.engine import stages
from mjforce.scenario.build import build
from mjforce.scenario.scenario import load

loop = sys.argv[1]
if loop == "split":
    dispatch.number = lambda step: dispatch.NOT_LISTED
late = []  # numba compiling, or loading from its cache, once the run's clock is going
compile_for_args = Dispatcher._compile_for_args
prepare = stages.Stages.compile

def watched(self, *args, **kws):
    if running:
        late.append(f"{self.py_func.__module__}.{self.py_func.__name__}")
    return compile_for_args(self, *args, **kws)

def prepared(self):
    global running
    seconds = prepare(self)
    running = True
    return seconds

running = False
Dispatcher._compile_for_args = watched
stages.Stages.compile = prepared
for name in ("paper-gpi", "realistic-levant"):
    running = False
    key = "python" if loop == "python" else "fast"
    result = build(load(name, ["simulation.duration_s=0.05", f'simulation.loop="{key}"'])).run()
    assert result.status == "ok", result.reason
print(json.dumps(sorted(set(late))))
"""


@pytest.mark.parametrize("loop", ["fast", "python", "split"])
def test_everything_is_compiled_before_the_clock_starts(loop: str) -> None:
    """Stages.compile() compiles (or loads) every compiled stage for the run's argument types
    before the run's clock starts, so the run itself compiles nothing and its wall time (and
    real-time factor) is the loop's. In a fresh process, where every first call would
    otherwise compile or load from numba's cache. (On the Python path the plugins' own
    update() may still compile the helpers it calls, mjforce.compiled.linalg's and the shared solve,
    on first use.)"""
    import json
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-c", _NOTHING_COMPILED_IN_THE_LOOP, loop], capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr
    late = json.loads(r.stdout)
    if loop == "python":  # the plugins' update() may compile their own helpers on first use
        late = [
            f
            for f in late
            if not f.startswith(
                (
                    "mjforce.compiled.linalg.",
                    "mjforce.compiled.kernel.solve_into",
                    "mjforce.compiled.kernel.transpose_solve_into",
                )
            )
        ]
    assert late == [], late


_EVERY_BUILT_IN = """
from mjforce.engine import dispatch
from mjforce.scenario.build import build
from mjforce.scenario.scenario import built_in_names, load

# every built-in, and the estimators no built-in holds (the composed scheme: three kernels fused)
cases = [(name, []) for name in built_in_names()] + [
    ("realistic-levant", ['estimator.name="levant-filtering"', "estimator.params={}"]),
    ("realistic-levant", ['estimator.name="levant-implicit"', "estimator.params={lipschitz = 1e5}",
                          'observer.name="momentum"', 'controller.force_source="observer"']),
] + [(name, [f'model.joint_friction_law="{law}"']) for name in ("paper-levant", "ur5-sphere-gpi")
     for law in ("stribeck", "lugre", "sigmoid")]  # the joint friction laws' applied force, every physics step
# whole tasks through every phase (a 2 mm approach, contact, a short slide, the retract)
whole = ["task.approach_m=0.002", "task.tf_s=0.1", "simulation.duration_s=0.6"]
cases += [("wave-levant", [*whole, 'controller.normal_source="fused"']),  # the wave's proxy, the force normal's code
          ("ur5-freeform-gpi-friction", whole)]  # the height field's proxy, GPI's Coulomb model, friction
# the fused step's own glue on two cases (without and with a whole task's extras); every other case
# runs its kernels split, one call each: the same functions indexing the same memory, each compiled
# once instead of once per combination of kernels (tests/test_fast_path.py: the fused step is the split one)
fused = {("paper-levant", ()), ("wave-levant", tuple(cases[-2][1]))}
number = dispatch.number
for name, extra in cases:
    dispatch.number = number if (name, tuple(extra)) in fused else (lambda step: dispatch.NOT_LISTED)
    for loop in ("fast", "python"):
        r = build(load(name, ["simulation.duration_s=0.02", f'simulation.loop="{loop}"', *extra])).run()
        assert r.status == "ok", (name, loop, r.status, r.reason)
print("ok")
"""


@pytest.mark.slow
def test_no_compiled_stage_reads_or_writes_out_of_bounds() -> None:
    """The kernels and the loop's compiled stages index the arena, MuJoCo's view and the step
    vector by offsets, which numba does not check by default: every built-in, on both paths, the
    joint friction laws on two of them, and whole tasks through every phase, compiled with numba's
    bounds checks on: the kernels split, one call each, but for two cases through the fused step.
    Its own cache, for the checks change the code: kept between runs under the user's cache
    folder, in a folder named for the sources' hash as the normal cache is, so that only changed
    code is compiled again."""
    import os
    import subprocess
    import sys

    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mjforce-boundscheck"
    env = {**os.environ, "NUMBA_BOUNDSCHECK": "1", "NUMBA_CACHE_DIR": str(base)}
    r = subprocess.run([sys.executable, "-c", _EVERY_BUILT_IN], capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]
