"""What is simulated and what the model knows of it: ``model`` and ``scene`` (robots in MuJoCo
and Pinocchio), ``dynamics`` (Pinocchio's model terms), ``surface``, ``contact`` (MuJoCo's
contact parameters), ``task`` and ``ik`` (the reference along the surface), ``rigid`` (the
rigid-contact force the task implies), ``model_error`` and ``surface_error`` (imperfect
knowledge) and ``validate`` (the analytic model against MuJoCo)."""
