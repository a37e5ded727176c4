"""``hexopt emulate maestro``: an emulated Pololu Mini Maestro on a pseudo-terminal, in real time.

``hexopt emulate maestro [--channels 12|18|24] [--model FILE] [--device-number N]``
    Serves :class:`~hexopt.emulators.maestro_emulator.MaestroEmulator` (compact, Pololu and
    Mini SSC protocols, user's guide §5) on a pty until Ctrl-C or SIGTERM, with the channel
    count of ``--channels``, else the model file's ``[controller] channels`` (a Mini Maestro
    24 for the Freenove robot's eighteen servos), else the smallest Mini Maestro the model's
    servo channels fit (12 for the paper robot's). The first line of
    standard output is the port path (flushed at once), for scripts::

        coproc EMU (exec hexopt emulate maestro --model models/paper_hexapod.toml)
        read -r port <&"${EMU[0]}"; hexopt servo --port "$port" --status; kill "$EMU_PID"

    The settings go to standard error. Without ``--model`` the Maestro has its factory
    settings (Min/Max 992-2000 µs, "On startup or error" Off: every channel starts off). With
    ``--model`` every servo channel is set up as the README tells a builder
    (:func:`hexopt.emulators.maestro_settings.builder_settings`): Min/Max covering the
    calibrated limits, "On startup or error" = Go to the model's stance, where the servos
    start, for either leg kind (hips and knees, or coxas, femurs and tibias).

Needs neither CasADi, matplotlib nor MuJoCo (nor pyserial: it opens no serial port), so it
runs on the onboard install. Exit code 0 when stopped by a signal, 2 for a bad model or
argument, or a pty that cannot be opened.
"""

from __future__ import annotations

import sys
import threading

from hexopt.cli.args import DEVICE_NUMBERS, int_in

#: Channel counts of the Mini Maestros.
MINI_MAESTRO_CHANNELS = (12, 18, 24)


def add_emulate_parser(subparsers):
    """Register ``emulate`` (with its one target, ``maestro``); returns the new parser."""
    p = subparsers.add_parser(
        "emulate", help="serve an emulated device on a pseudo-terminal (Maestro)",
        description="Emulated hardware for testing your own software, or hexopt's, without "
                    "the device.")
    targets = p.add_subparsers(dest="device", required=True, metavar="DEVICE")
    m = targets.add_parser(
        "maestro", help="a Pololu Mini Maestro on a pty, in real time",
        description="Serve an emulated Pololu Mini Maestro (compact, Pololu and Mini SSC "
                    "protocols) on a pseudo-terminal in real time. Prints the port path on "
                    "the first line of standard output, runs until Ctrl-C or SIGTERM.")
    m.add_argument("--channels", type=int, choices=MINI_MAESTRO_CHANNELS, default=None,
                   help="channel count (default: the model's [controller] channels, else the "
                        "smallest Mini Maestro the model's channels fit, else 12)")
    m.add_argument("--model", metavar="FILE",
                   help="set each servo channel's Min/Max and home (Go to the stance) from "
                        "this model's servo calibrations")
    m.add_argument("--device-number", type=int_in(*DEVICE_NUMBERS), default=12, metavar="N",
                   help="the emulated Maestro's Pololu protocol device number (default 12, "
                        "the factory's)")
    m.set_defaults(func=emulate_maestro_main)
    return p


def _settings(args):
    """The emulated Maestro's settings from the arguments (ValueError, HexoptError, OSError)."""
    import dataclasses

    from hexopt.emulators.maestro_settings import MaestroSettings, builder_settings

    if args.model:
        from hexopt.robot.model import load_model

        model = load_model(args.model)
        n = args.channels if args.channels is not None else _declared_channels(args.model)
        settings = builder_settings(model, n, on_error="go to")
    else:
        settings = MaestroSettings.factory(args.channels or 12)
    return dataclasses.replace(settings, device_number=args.device_number)


def _declared_channels(path):
    """The channel count the model file's ``[controller]`` gives its Maestro, or None (no
    such key: the smallest Mini Maestro the servos fit). The file has been loaded, so it
    parses and the count is a Maestro's."""
    import tomllib

    with open(path, "rb") as f:
        table = tomllib.load(f).get("controller", {})
    return table.get("channels") if table.get("kind", "maestro") == "maestro" else None


def _describe(settings, port, model):
    from hexopt.emulators.maestro_settings import HOME_IGNORE, HOME_OFF

    n = len(settings.channels)
    lines = [f"# emulated Mini Maestro {n} on {port}: device number {settings.device_number}, "
             f"Mini SSC offset {settings.mini_ssc_offset}, CRC off"
             + (f", channel settings for {model}" if model else ", factory settings")]
    lines.append("# channel  min_us  max_us  on startup or error")
    for c, s in enumerate(settings.channels):
        home = {HOME_OFF: "Off", HOME_IGNORE: "Ignore"}.get(s.home) or f"Go to {float(s.home):.2f} us"
        lines.append(f"# {c:7d}  {s.min_us:6.0f}  {s.max_us:6.0f}  {home}")
    lines.append("# Ctrl-C or SIGTERM stops it")
    return "\n".join(lines)


def emulate_maestro_main(args, *, out=None, err=None, stop=None):
    """Run ``hexopt emulate maestro``.

    Parameters
    ----------
    args : argparse.Namespace
        From the parser of :func:`add_emulate_parser`.
    out, err : file, optional
        Default ``sys.stdout`` / ``sys.stderr``.
    stop : threading.Event, optional
        Set it to stop serving (tests); the command otherwise runs until a stop signal.

    Returns
    -------
    int
        0 when stopped, 2 when the model or the arguments are wrong or the server failed.
    """
    from hexopt.clock import RealClock
    from hexopt.emulators.maestro_emulator import MaestroEmulator
    from hexopt.emulators.pty_server import PtyMaestroServer
    from hexopt.errors import EXIT_FAULT, HexoptError
    from hexopt.stop_signals import StopSignals

    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    try:
        settings = _settings(args)
    except (HexoptError, OSError, ValueError) as exc:
        print(f"error: hexopt emulate maestro: {exc}", file=err)
        return EXIT_FAULT
    stop = threading.Event() if stop is None else stop
    server = PtyMaestroServer(MaestroEmulator(clock=RealClock(), settings=settings))
    with StopSignals():
        try:
            try:
                server.start()
            except OSError as exc:
                print(f"error: hexopt emulate maestro: cannot open a pseudo-terminal: {exc}",
                      file=err)
                return EXIT_FAULT
            print(server.port_path, file=out, flush=True)
            print(_describe(settings, server.port_path, args.model), file=err, flush=True)
            while server.running and not stop.wait(0.2):
                pass
        except KeyboardInterrupt:
            pass
        finally:
            server.stop()
    if server.error is not None:
        print(f"error: hexopt emulate maestro: the pty server on {server.port_path} stopped: "
              f"{server.error}", file=err)
        return EXIT_FAULT
    return 0
