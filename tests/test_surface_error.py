"""Issue 19: surface error (mjforce.world.surface_error). The plan, the IK and the known normal assume a
surface moved off MuJoCo's; the tip starts on the true one; the truth is unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjforce.errors import InputError
from mjforce.scenario import scenario
from mjforce.scenario.build import build
from mjforce.world.surface import Circle, Cylinder, Plane, Sphere
from mjforce.world.surface_error import SurfaceError, assumed

START, END = np.array([0.32, 0.06]), np.array([0.48, 0.06])
CIRCLE = Circle((0.4, 0.0), 0.1)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0)))


def test_tilt_turns_the_surface_about_the_start_into_the_true_one() -> None:
    tilted = assumed(CIRCLE, START, END, SurfaceError(tilt_deg=2.0))
    assert abs(tilted.distance(START)) < 1e-12  # through the start point
    assert _angle_deg(tilted.normal(START), CIRCLE.normal(START)) == pytest.approx(2.0, rel=1e-9)
    assert CIRCLE.distance(tilted.closest_point(END)) < 0  # its far end lies inside the true surface
    other = assumed(CIRCLE, START, END, SurfaceError(tilt_deg=-2.0))
    assert CIRCLE.distance(other.closest_point(END)) > 0


def test_offset_and_radius_scale() -> None:
    off = assumed(CIRCLE, START, END, SurfaceError(offset_m=0.001))
    assert off.distance(START) == pytest.approx(-0.001, abs=1e-12)  # the start lies 1 mm inside it
    assert np.allclose(off.normal(START), CIRCLE.normal(START))
    big = assumed(CIRCLE, START, END, SurfaceError(radius_scale=1.5))
    assert big.radius == pytest.approx(0.15) and abs(big.distance(START)) < 1e-12
    assert np.allclose(big.normal(START), CIRCLE.normal(START))


@pytest.mark.parametrize(
    "surface",
    [Sphere((0.5, 0.1, 0.1), 0.15), Cylinder((0.5, 0.1, 0.1), (0.0, 1.0, 0.0), 0.15), Plane((0, 0, 0.2), (0, 0, 1))],
)
def test_surface_error_in_3d(surface) -> None:
    start = surface.closest_point(np.array([0.5, 0.0, 0.3]))
    end = surface.closest_point(np.array([0.5, 0.2, 0.3]))
    err = SurfaceError(offset_m=0.002, tilt_deg=3.0, radius_scale=1.0 if isinstance(surface, Plane) else 1.2)
    a = assumed(surface, start, end, err)
    assert a.distance(start) == pytest.approx(-0.002, abs=1e-9)
    assert _angle_deg(a.normal(a.closest_point(start)), surface.normal(start)) == pytest.approx(3.0, rel=1e-6)


def test_a_plane_has_no_radius() -> None:
    with pytest.raises(InputError, match=r"surface_error\.radius_scale: only for curved surfaces"):
        build(scenario.load("ur5-plane-levant", ["surface_error.radius_scale=1.1"]))


def test_the_tip_starts_on_the_true_surface_and_the_plan_on_the_assumed_one() -> None:
    sim = build(scenario.load("paper-levant", ["surface_error.offset_m=0.001", "surface_error.tilt_deg=2"]))
    x0 = sim.robot.dynamics.tip_position(sim.q0)[:2]
    assert abs(sim.surface.distance(x0)) < 1e-9
    xd0 = sim.task.reference(0.0).xd
    assert sim.assumed_surface.distance(xd0) == pytest.approx(0.0, abs=1e-9)
    assert sim.surface.distance(xd0) == pytest.approx(0.001, abs=1e-6)
    assert sim.surface == CIRCLE  # MuJoCo's surface, for the truth and the metrics


def test_an_exact_surface_error_is_bit_identical() -> None:
    sets = ["simulation.duration_s=0.3"]
    a = build(scenario.load("paper-levant", sets)).run()
    b = build(scenario.load("paper-levant", [*sets, "surface_error.offset_m=0", "surface_error.tilt_deg=0"])).run()
    for key, x in a.series.items():
        assert np.array_equal(x, b.series[key], equal_nan=True), key


def test_the_known_normal_is_the_assumed_one_on_both_paths() -> None:
    """The Levant scheme's known-surface normal comes from the assumed surface (tilted 2 deg at
    the start), the recorded normal from the true one; both loop paths to the bit."""
    sets = ["surface_error.tilt_deg=2", "simulation.duration_s=0.3"]
    fast = build(scenario.load("paper-levant", sets)).run()
    slow = build(scenario.load("paper-levant", [*sets, "simulation.loop=python"])).run()
    assert fast.fast_path and not slow.fast_path
    for key, x in fast.series.items():
        assert np.array_equal(x, slow.series[key], equal_nan=True), key
    s = fast.series
    assert _angle_deg(s["normal_used"][1], s["normal"][1]) == pytest.approx(2.0, abs=0.05)
