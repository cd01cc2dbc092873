"""The app and its conventions, and the one place where errors become a line and an exit code.

Every :class:`~reflectfilter.errors.ReflectFilterError` and every usage error is caught
in :func:`main` once and becomes one line on stderr with exit code 2. The conventions of
command-line tools hold for every command added with ``@app.command``: ``-h`` as well as
``--help``, whole one-line summaries in ``reflectfilter --help``, and placeholders that
say what goes there (``SCAN...``, ``[SCENE]...``), not the Python type.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Annotated, Any

import typer
from typer.core import TyperArgument, TyperCommand, TyperGroup

from reflectfilter.errors import ReflectFilterError

__all__ = ["app", "echo_err", "interrupts", "main"]


def _placeholder(arg: TyperArgument) -> str:
    """``SCAN...`` for a required list, ``[SCENE]...`` for an optional one."""
    name = arg.metavar or (arg.name or "").upper()
    many = "..." if arg.nargs != 1 else ""
    return f"{name}{many}" if arg.required else f"[{name}]{many}"


class _Command(TyperCommand):
    """A command whose arguments read ``SCAN...`` in its usage line and help."""

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        pieces += [_placeholder(p) for p in self.get_params(ctx) if isinstance(p, TyperArgument)]
        return pieces

    def format_options(self, ctx: Any, formatter: Any) -> None:
        args, opts = [], []
        for param in self.get_params(ctx):
            record = param.get_help_record(ctx)
            if record is None:
                continue
            if isinstance(param, TyperArgument):
                args.append((_placeholder(param), record[1]))
            else:
                opts.append(record)
        for title, rows in (("Arguments", args), ("Options", opts)):
            if rows:
                with formatter.section(title):
                    formatter.write_dl(rows)


def summary(cmd: Any) -> str:
    """A command's one-line summary: its short help, or its docstring's first paragraph."""
    text = cmd.short_help or (cmd.help or "").split("\n\n")[0]
    return " ".join(str(text).split())


class _Group(TyperGroup):
    """Lists every command with its whole summary (click cuts them at the terminal's width)."""

    def format_commands(self, ctx: Any, formatter: Any) -> None:
        rows = [
            (name, summary(cmd))
            for name in self.list_commands(ctx)
            if (cmd := self.get_command(ctx, name)) is not None and not cmd.hidden
        ]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


class _App(typer.Typer):
    def command(self, name: str | None = None, **kwargs: Any) -> Callable[[Any], Any]:
        kwargs.setdefault("cls", _Command)
        return super().command(name, **kwargs)


app = _App(
    cls=_Group,
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
    help="Find mirrors and glass in multi-echo lidar scans and clean the scans.",
)


def _print_version(value: bool) -> None:
    if value:
        from importlib.metadata import PackageNotFoundError, version

        try:
            typer.echo(f"reflectfilter {version('reflectfilter')}")
        except PackageNotFoundError:  # a source tree on the path, never installed
            raise ReflectFilterError("--version: reflectfilter is not installed") from None
        raise typer.Exit()


@app.callback()
def _options(
    version: Annotated[
        bool,
        typer.Option(
            "--version", is_eager=True, callback=_print_version, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    pass


def echo_err(message: str) -> None:
    typer.echo(message, err=True)


class _Interrupts:
    """Ctrl-C (SIGINT) and SIGTERM: at once an exception, so that every output being written
    is removed whole; while a batch runs, the first asks it to stop after the scans in
    progress (their outputs complete), and only a second one breaks off at once."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.batch = False
        self.reported = False

    def __call__(self, signum: int, frame: object) -> None:
        first = self.signum is None
        self.signum = signum if first else self.signum
        if not (self.batch and first):
            raise KeyboardInterrupt

    @property
    def exit_code(self) -> int:
        return 128 + (self.signum or signal.SIGINT)

    @contextlib.contextmanager
    def installed(self) -> Iterator[None]:
        if threading.current_thread() is not threading.main_thread():
            yield  # only the main thread may handle signals
            return
        before = {sig: signal.signal(sig, self) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for sig, handler in before.items():
                signal.signal(sig, handler)


interrupts = _Interrupts()


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turning every known error into one line and exit code 2."""
    interrupts.signum, interrupts.reported = None, False
    try:
        with interrupts.installed():
            # Outside standalone mode, click hands back a command's typer.Exit code as value.
            code = app(args=argv, prog_name="reflectfilter", standalone_mode=False)
    except ReflectFilterError as exc:
        echo_err(f"reflectfilter: error: {exc}")
        return 2
    except typer.Exit as exc:
        return int(exc.exit_code)
    except (typer.Abort, KeyboardInterrupt):
        echo_err("reflectfilter: aborted")
        return interrupts.exit_code
    except typer.TyperException as exc:  # usage errors: bad option, missing argument, ...
        message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        if type(exc).__name__ == "NoArgsIsHelpError":  # bare `reflectfilter`: the help
            typer.echo(message)
            return 0
        echo_err(f"reflectfilter: error: {message}")
        return 2
    if interrupts.signum is not None and not interrupts.reported:
        # typer turns the KeyboardInterrupt of a signal into exit code 130 on its own.
        echo_err("reflectfilter: aborted")
        return interrupts.exit_code
    return code if isinstance(code, int) else 0
