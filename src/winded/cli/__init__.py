"""The `winded` command.  Thin: each sub-command lives in its own module of this package,
parses options, calls the library and maps expected errors to exit code 2 (bad input) or 1
(the system refused: disk full, permission denied), one line each.

A command module defines `register(app: typer.Typer) -> None`; `winded animate` has a quick
path without typer (winded.cli.quick) for the plain command lines.  Modules are listed in
`COMMAND_MODULES`; one that is not there yet is skipped.
"""
from __future__ import annotations

import importlib
import sys
from typing import Optional

from winded.errors import WindedError

COMMAND_MODULES = ("demo", "animate", "mechanics", "physiology", "fit_heart", "calibrate", "fit_face",
                   "export", "preview", "live", "replay", "crowd", "batch", "layer", "server")

_app = None


def get_app():
    """The typer application with every command registered, built on first use (typer costs
    about 0.15 s to import; the quick path of `winded animate` does without it)."""
    global _app
    if _app is not None:  # main() may run many times in one process (tests): build once
        return _app
    import typer

    app = typer.Typer(
        name="winded",
        help="winded: the face of physical effort, from body motion.",
        add_completion=False,
        no_args_is_help=True,
        pretty_exceptions_enable=False,
        # plain click help: typer's rich help imports rich.markdown & co. (about 0.2 s, more than
        # the rest of `winded --help`; bench/cli_startup.py)
        rich_markup_mode=None,
        context_settings={"help_option_names": ["-h", "--help"]},
    )

    def _version(value: bool) -> None:
        if value:
            from winded import __version__

            sys.stdout.write(f"winded {__version__}\n")
            raise typer.Exit()

    @app.callback()
    def _root(version: Optional[bool] = typer.Option(None, "--version", callback=_version, is_eager=True,
                                                     help="Print the version and exit.")) -> None:
        """winded: the face of physical effort, from body motion."""

    for name in COMMAND_MODULES:
        modname = f"winded.cli.{name}"
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as e:
            if e.name == modname:
                continue
            raise
        mod.register(app)
    _app = app
    return app


def __getattr__(name):
    if name == "app":
        return get_app()
    raise AttributeError(name)


def error_exit(message: str, code: int = 2) -> None:
    """One line on stderr, then exit (no traceback)."""
    sys.stderr.write(f"winded: error: {message}\n")
    raise SystemExit(code)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line each (no source line): winded's own as 'winded: warning: ...'."""
    from winded.errors import WindedWarning

    if issubclass(category, WindedWarning):
        sys.stderr.write(f"winded: warning: {message}\n")
    else:
        sys.stderr.write(f"winded: warning: {category.__name__}: {message}\n")


def main(argv: list[str] | None = None) -> None:
    import warnings

    warnings.showwarning = _show_warning
    try:
        if (sys.argv[1:] if argv is None else list(argv))[:1] == ["animate"]:
            from winded.cli.quick import run_animate  # without typer when the line is plain

            run_animate((sys.argv[1:] if argv is None else list(argv))[1:])  # exits when it ran
        get_app()(args=argv, standalone_mode=True)
    except WindedError as e:
        error_exit(str(e))
    except OSError as e:  # the machine, not the input: disk full, permission denied, ... (exit 1)
        where = f"{e.filename}: " if e.filename else ""
        error_exit(f"{where}{e.strerror or e}", code=1)
    except KeyboardInterrupt:
        sys.stderr.write("winded: interrupted\n")
        raise SystemExit(130)
