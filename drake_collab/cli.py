"""The ``drake-collab`` command line.

Bad input exits with status 2 and one line on stderr naming the file and the
problem; no traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_collab._version import __version__
from drake_collab.exceptions import DrakeCollabError

__all__ = ["main"]


def _refuse_input_overwrite(out: Path, *inputs) -> None:
    for given in inputs:
        if given is not None and Path(given).exists() and out.exists() and out.samefile(given):
            raise DrakeCollabError(f"--out {out} is one of the inputs; choose another path")


def _cmd_ik(args) -> int:
    import numpy as np

    from drake_collab.ik import IkConfig, solve_trajectory_ik
    from drake_collab.io.tabular import load_trajectory_csv
    from drake_collab.quickstart import write_joint_csv
    from drake_collab.robot import load_robot

    out = Path(args.out)
    _refuse_input_overwrite(out, args.poses)
    trajectory = load_trajectory_csv(args.poses)
    robot = load_robot(args.robot, end_effector=args.end_effector)
    config = IkConfig(mode=args.mode, position_only=args.position_only)
    result = solve_trajectory_ik(
        robot, trajectory.positions, trajectory.quaternions, config=config
    )
    write_joint_csv(out, trajectory.times, robot.joint_names, result.q, result.success,
                    result.position_error, result.orientation_error)
    print(
        f"{robot.name}: {int(result.success.sum())}/{result.num_frames} frames reached, "
        f"max position error {1e3 * result.position_error.max():.3f} mm, "
        f"max orientation error {np.rad2deg(np.nanmax(result.orientation_error, initial=0)):.3f}"
        f" deg -> {out}"
    )
    return 0


def _cmd_demo(args) -> int:
    from drake_collab.quickstart import run_circle_demo

    figures = run_circle_demo(args.out)
    print(
        f"circle: {figures['reached']}/{figures['frames']} frames reached, max position error "
        f"{1e3 * figures['max_position_error_m']:.3f} mm -> {args.out}"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drake-collab", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"drake-collab {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    ik = sub.add_parser("ik", help="trajectory IK of a CSV of poses (t,x,y,z,qw,qx,qy,qz)")
    ik.add_argument("--poses", required=True, help="CSV with header t,x,y,z[,qw,qx,qy,qz]")
    ik.add_argument("--robot", default="iiwa14", help="iiwa14, lwr4 or a URDF/SDF path")
    ik.add_argument("--end-effector", default=None, help="end-effector frame name")
    ik.add_argument("--mode", choices=("soft", "constrained"), default="soft")
    ik.add_argument("--position-only", action="store_true")
    ik.add_argument("--out", required=True, help="joint trajectory CSV to write")
    ik.set_defaults(func=_cmd_ik)

    demo = sub.add_parser("demo", help="the demo job `make demo` runs")
    demo.add_argument("--out", default="out/demo", help="output folder")
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (DrakeCollabError, OSError) as err:
        print(f"drake-collab {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
