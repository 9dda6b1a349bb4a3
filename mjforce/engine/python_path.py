"""The Python path's estimator and controller stages: the plugins' ``update()`` over the step vector.

A plugin's ``update()`` is its readable reference, and the path every plugin
without a compiled kernel takes. These two stages turn the step vector's
signals into the plugin's inputs (``Measurement``, ``ControlInput``: copies,
so a plugin cannot change the loop's memory) and write its outputs back; the
fast path calls the kernels on the same signals instead, to the same bits.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from mjforce.compiled import signals as S
from mjforce.engine.config import SimConfig
from mjforce.plugins.controller import ControlInput, Controller
from mjforce.plugins.estimator import Estimator, GroundTruth, Measurement
from mjforce.world.task import Reference


class PythonPath:
    """The estimator and controller stages through ``update()``. ``bus`` is the step vector,
    ``L`` its offsets and ``sl`` each signal's slice (``mjforce.compiled.signals.Layout``)."""

    def __init__(
        self,
        estimator: Estimator,
        controller: Controller,
        bus: np.ndarray,
        L: np.ndarray,
        sl: dict[int, slice],
        config: SimConfig,
        observer: Estimator | None = None,
    ) -> None:
        self.estimator, self.controller, self.observer = estimator, controller, observer
        self.bus, self.L, self.sl = bus, L, sl
        self.estimator_truth = type(estimator).uses_truth
        self.observer_truth = observer is not None and type(observer).uses_truth
        self.no_force, self.no_normal = config.force_source == "none", config.normal_source == "none"

    def estimate(self) -> None:
        """The measurement (and the truth, for an estimator that asks for it) to ``update()``;
        its velocity, force and normal (NaN: not estimated) into the step vector. Then the
        observer's, given the estimator's velocity: its force and normal into the observer's
        signals."""
        b, sl, L = self.bus, self.sl, self.L
        truth = None
        if self.estimator_truth or self.observer_truth:
            truth = GroundTruth(
                b[sl[S.QDOT]].copy(), float(b[L[S.F]]), b[sl[S.NORMAL]].copy(), bool(b[L[S.IN_CONTACT]])
            )
        f = float(b[L[S.F_MEAS]])
        m = Measurement(
            float(b[L[S.T]]),
            b[sl[S.Q_MEAS]].copy(),
            b[sl[S.TAU_PREV]].copy(),
            None if math.isnan(f) else f,
            truth if self.estimator_truth else None,
        )
        est = self.estimator.update(m)
        b[sl[S.QDOT_HAT]] = est.qdot
        b[L[S.F_HAT]] = np.nan if est.force_N is None else est.force_N
        b[sl[S.NORMAL_HAT]] = np.nan if est.normal is None else est.normal
        b[sl[S.F_HAT_VEC]] = np.nan if est.force_vector is None else est.force_vector
        if self.observer is not None:
            seen = truth if self.observer_truth else None
            obs = self.observer.update(replace(m, truth=seen, qdot_estimate=b[sl[S.QDOT_HAT]].copy()))
            b[L[S.F_OBS]] = np.nan if obs.force_N is None else obs.force_N
            b[sl[S.NORMAL_OBS]] = np.nan if obs.normal is None else obs.normal
            b[sl[S.F_OBS_VEC]] = np.nan if obs.force_vector is None else obs.force_vector

    def control(self) -> None:
        """The estimates, the reference and the sources' force and normal (None where the source
        is "none") to ``update()``; its torque into the step vector."""
        b, sl, L = self.bus, self.sl, self.L
        f, normal = float(b[L[S.F_USED]]), b[sl[S.NORMAL_USED]]
        ref = Reference(
            b[sl[S.QD]].copy(), b[sl[S.QD_DOT]].copy(), b[sl[S.QD_DDOT]].copy(), b[sl[S.XD]].copy(), float(b[L[S.F_D]])
        )
        u = ControlInput(
            float(b[L[S.T]]),
            b[sl[S.Q_MEAS]].copy(),
            b[sl[S.QDOT_HAT]].copy(),
            None if self.no_force else f,
            None if self.no_normal else normal.copy(),
            ref,
        )
        b[sl[S.TAU]] = self.controller.update(u)
