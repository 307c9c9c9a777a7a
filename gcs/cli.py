"""The `eepp` command: one subcommand per module in `gcs.commands`.

Each command module exposes `register(subparsers) -> None`, which adds its parser and sets
`func(args) -> int` as the parser default. Errors the user can act on become one line on
stderr and a non-zero exit code; a traceback is shown only with EEPP_DEBUG=1.

Only the module of the command being run is imported (`eepp logbook packs` does not pay for
scipy, which the battery and calibration commands load); the list of every command
(`eepp --help`, an unknown command) imports them all. So a command module's top level should
stay light, and this module imports the planner's parsers only when a value is parsed.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Callable, Sequence
from re import Match

from battery.errors import BatteryInputError
from gcs.errors import UserError
from planner.errors import PlanError

# command name -> its module, in the order `eepp --help` lists them
COMMANDS = {
    "battery": "gcs.commands.battery",
    "plan": "gcs.commands.plan",
    "sitl": "gcs.commands.sitl",
    "fly": "gcs.commands.fly",
    "analyze": "gcs.commands.analyze",
    "demo": "gcs.commands.demo",
    "experiment": "gcs.commands.experiment",
    "calibrate": "gcs.commands.calibrate",
    "logbook": "gcs.commands.logbook",
}
HELP_FLAGS = ("-h", "--help")

USER_ERRORS = (UserError, BatteryInputError, PlanError, OSError)


class Parser(argparse.ArgumentParser):
    """argparse, but a value made of numbers and commas ("-33.86,151.2") is a value.

    argparse reads every word starting with '-' as an option unless it is a bare negative
    number, so `--from -33.86,151.2` (the southern or western hemisphere) failed with
    "expected one argument". Subcommand parsers are built from this class too.
    """

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._negative_number_matcher = _NumberListMatcher()  # type: ignore[assignment]  # argparse only calls .match

    def error(self, message: str) -> None:  # type: ignore[override]
        # one line like every other user error, not usage + message
        self.exit(2, f"eepp: error: {' '.join(message.split())} (see `{self.prog} --help`)\n")


class _NumberListMatcher:
    """planner.geo.NUMBER_LIST_PATTERN, imported only for a word that can start a number.

    argparse asks the matcher about every option name it registers and every word starting
    with '-'; planner.geo brings numpy and pyproj, which most commands never need.
    """

    def match(self, text: str) -> Match[str] | None:
        # the pattern needs '-' then a digit, '.' or whitespace: nothing else can match
        if (
            len(text) < 2
            or text[0] != "-"
            or not (text[1].isdigit() or text[1] == "." or text[1].isspace())
        ):
            return None
        from planner.geo import NUMBER_LIST_PATTERN

        return NUMBER_LIST_PATTERN.match(text)


def latlon_type(with_alt: bool = False) -> Callable[[str], tuple[float, ...]]:
    """An argparse `type=` for LAT,LON (or LAT,LON,ALT): planner.geo.parse_latlon's checks."""

    def parse(text: str) -> tuple[float, ...]:
        from planner.geo import parse_latlon

        try:
            return parse_latlon(text, with_alt=with_alt)
        except PlanError as exc:  # argparse adds "argument --from: "
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = "LAT,LON,ALT" if with_alt else "LAT,LON"
    return parse


def bounds_type(text: str) -> tuple[float, float, float, float]:
    """An argparse `type=` for S,W,N,E in degrees."""
    from planner.geo import parse_bounds

    try:
        return parse_bounds(text)
    except PlanError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


class _Version(argparse.Action):
    """argparse's "version" action, reading the version only when asked (it costs tens of
    milliseconds at every start otherwise)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> None:
        from gcs import __version__

        print(f"eepp {__version__}")
        parser.exit()


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The `eepp` parser. Given the command line it is for, only the command that line runs is
    registered (its module imported); without one, every command."""
    parser = Parser(
        prog="eepp",
        description="Plan shortest (SPP) and energy-efficient (EEPP) drone routes, fly them "
        "over MAVLink, estimate per-cell battery SOC/SOP live, analyse recorded flights. "
        "Without a subcommand, opens the terminal app.",
    )
    parser.add_argument("--version", action=_Version, nargs=0, help="show the version and exit")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in commands_needed(argv):
        module_name = COMMANDS[name]
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:  # that command is not part of this build
                continue
            raise
        module.register(subparsers)
    return parser


def commands_needed(argv: Sequence[str] | None) -> tuple[str, ...]:
    """The commands a command line needs registered: the one it names; none when it names
    none and asks for no help (the app, --version, a bad option); all to list them (--help,
    a command we do not have) or when the line is not known."""
    if argv is None:
        return tuple(COMMANDS)
    # the top level has no option taking a value, so the first other word is the command
    word = next((w for w in argv if not w.startswith("-")), None)
    if word in COMMANDS:
        return (word,)
    asks_help = any(
        w in HELP_FLAGS or (w.startswith("--h") and "--help".startswith(w)) for w in argv
    )
    if word is None and not asks_help:
        return ()
    return tuple(COMMANDS)


def _open_app(args: argparse.Namespace) -> int:
    from gcs.tui.app import run_app

    return run_app()


def main(argv: Sequence[str] | None = None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    parser = build_parser(argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version or a bad option: the code argparse chose
        return exc.code if isinstance(exc.code, int) else 2
    func = getattr(args, "func", _open_app)
    try:
        return int(func(args) or 0)
    except KeyboardInterrupt:
        print("eepp: interrupted", file=sys.stderr)
        return 130
    except USER_ERRORS as exc:
        if os.environ.get("EEPP_DEBUG"):
            raise
        print(f"eepp: error: {_one_line(exc)}", file=sys.stderr)
        return getattr(exc, "exit_code", 2)
    except Exception as exc:  # noqa: BLE001 - the last line of defence against a traceback
        if os.environ.get("EEPP_DEBUG"):
            raise
        print(
            f"eepp: internal error: {type(exc).__name__}: {_one_line(exc)} "
            "(run with EEPP_DEBUG=1 for the traceback)",
            file=sys.stderr,
        )
        return 70


def _one_line(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename and str(exc.filename) not in text:
        text = f"{exc.filename}: {text}"
    return " ".join(text.split())


if __name__ == "__main__":
    sys.exit(main())
