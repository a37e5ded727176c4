"""The ``hexopt`` command line.

Sub-commands (``hexopt COMMAND --help`` for each)::

    level      level the body: the MuJoCo twin (--sim, default scenario: the paper's Fig. 7)
               or the real robot (--port, --i2c-bus)
    walk       walk on the slope with the body level (--sim: the twin; --port: the robot)
    calibrate  identify the IMU level reference and the knee servos (once, before levelling)
    plot       plot a levelling log (CSV) like the paper's Figs. 7-8
    envelope   the reachable slope envelope of a model (JSON and polar plot)
    design     design exploration: vary a model's keys, the envelope and margins of every candidate
    plot-leg   draw a model's leg linkage at several knee angles
    codegen    generate and compile the C levelling solver into build/<model>/
    bench      solve-time benchmark: compiled C, runtime, CasADi SQP and IPOPT, closed form
    twin-bench levelling benchmark on the twin: iterations and time to band over yaws
    walk-bench walking benchmark on the twin: speed, true tilt, slip, the loop's tick cost
    imu        live roll, pitch and stillness from an MPU-6050 (bring-up)
    servo      send one servo target or read the Maestro's status (bring-up)
    emulate    serve an emulated Maestro on a pseudo-terminal (hexopt emulate maestro)

Expected faults (bad model file, missing solver library, hardware errors, a bad argument, an
optional package that is not installed) print one ``error: ...`` line and exit with code 2;
no traceback.
"""

from __future__ import annotations

import argparse
import sys

from hexopt.cli.args import OneLineParser
from hexopt.cli.packages import translating_missing_packages
from hexopt.errors import EXIT_FAULT, run_command  # noqa: F401 - EXIT_FAULT: the CLI's contract


def _add_plot_leg(sub) -> None:
    p = sub.add_parser("plot-leg", help="draw the leg linkage (points A..I) and the tip path; a "
                                        "3-DOF leg in its plane and the legs from above")
    p.add_argument("model", help="model file (models/*.toml)")
    p.add_argument("-o", "--output", default="leg.png", help="image file to write (default: leg.png)")
    p.add_argument("--knees", type=int, default=5,
                   help="how many knee angles to draw (default: 5; a 3-DOF leg: femur angles)")

    def run(args) -> int:
        from hexopt.robot.leg_kinds import SERIAL_3DOF
        from hexopt.robot.model import load_model

        model = load_model(args.model)
        if model.leg_kind == SERIAL_3DOF:
            from hexopt.plotting.serial_leg import plot_serial_legs, serial_reach_report

            plot_serial_legs(model, args.output, n_poses=args.knees)
            print(serial_reach_report(model))
        else:
            from hexopt.plotting.leg import plot_leg, reach_report

            plot_leg(model, args.output, n_knees=args.knees)
            print(reach_report(model))
        print(f"wrote {args.output}")
        return 0

    p.set_defaults(func=run)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command registered."""
    from hexopt.bench.solver import add_bench_parser
    from hexopt.bench.twin_bench import add_twin_bench_parser
    from hexopt.bench.walk_bench import add_walk_bench_parser
    from hexopt.codegen.cli import add_codegen_parser
    from hexopt.cli.calibrate import add_calibrate_parser
    from hexopt.cli.drivers import add_imu_parser, add_servo_parser
    from hexopt.cli.emulate import add_emulate_parser
    from hexopt.cli.design import add_design_parser
    from hexopt.cli.envelope import add_envelope_parser
    from hexopt.cli.level import add_level_parser, add_plot_parser
    from hexopt.cli.walk import add_walk_parser

    parser = OneLineParser(prog="hexopt", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_level_parser(sub)
    add_walk_parser(sub)
    add_calibrate_parser(sub)
    add_plot_parser(sub)
    add_envelope_parser(sub)
    add_design_parser(sub)
    _add_plot_leg(sub)
    add_codegen_parser(sub)
    add_bench_parser(sub)
    add_twin_bench_parser(sub)
    add_walk_bench_parser(sub)
    add_imu_parser(sub)
    add_servo_parser(sub)
    add_emulate_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``hexopt`` console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    return run_command(translating_missing_packages(args.func, args.command), args)


if __name__ == "__main__":
    sys.exit(main())
