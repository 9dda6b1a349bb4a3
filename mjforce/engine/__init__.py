"""The per-step loop: ``simulation`` (the loop and its result), ``config`` (its settings),
``stages`` (the stages of a control step, in order), ``step`` (their compiled forms),
``verdict`` (whether a step ends the run), ``dispatch`` (the built-in kernels the fused step
knows), ``readout`` (what is read from MuJoCo), ``metrics`` (the figures of merit, summed each
step) and ``mujoco_warnings`` (MuJoCo's warnings as Python's)."""
