"""The ``mjforce`` command.

Exit codes: 0 success, 1 the run failed (or a check did not pass), 2 bad input.
Errors are one line on stderr; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from mjforce.errors import InputError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _validate_model(args: argparse.Namespace) -> int:
    from mjforce.model import EXAMPLE_ROBOTS, load_robot
    from mjforce.validate import TOLERANCE, compare

    names = args.model or ["paper", *EXAMPLE_ROBOTS]
    worst = 0.0
    print(
        f"Pinocchio vs MuJoCo, {args.states} random states each (relative error, tol {TOLERANCE:g})"
    )
    print(f"{'model':<24} {'n':>3} {'H':>10} {'Cqd+g':>10} {'g':>10} {'J':>10}")
    for name in names:
        robot = load_robot(name)
        a = compare(robot, states=args.states, seed=args.seed)
        worst = max(worst, a.worst())
        flag = "" if a.ok() else "  FAIL"
        print(
            f"{name!s:<24} {robot.n:>3} {a.H:10.2e} {a.bias:10.2e} "
            f"{a.gravity:10.2e} {a.jacobian:10.2e}{flag}"
        )
    ok = worst <= TOLERANCE
    print(f"largest disagreement {worst:.2e}: {'ok' if ok else 'exceeds tolerance'}")
    return EXIT_OK if ok else EXIT_FAILED


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mjforce", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(dest="command", required=True)

    v = sub.add_parser("validate-model", help="compare Pinocchio with MuJoCo on random states")
    v.add_argument(
        "model",
        nargs="*",
        help="'paper', an example-robot-data name (double_pendulum, ur5, z1) or an MJCF file; "
        "default: all built-in robots",
    )
    v.add_argument("--states", type=int, default=100)
    v.add_argument("--seed", type=int, default=0)
    v.set_defaults(func=_validate_model)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except InputError as e:
        if args.debug:
            raise
        print(f"mjforce: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
