"""What every ``fibertab`` command shares: one-line errors, output and size checks before any work,
optional dependencies checked up front, and progress on stderr.

Nothing here imports more than click and the standard library, so ``fibertab --help`` stays fast.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import click

from fibertab.errors import FibertabError, ParameterError

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
GiB = float(1 << 30)


def fail(exc: FibertabError) -> click.ClickException:
    """A library error as a click error: usage errors (exit 2) for bad parameters, else exit 1."""
    return click.UsageError(str(exc)) if isinstance(exc, ParameterError) else click.ClickException(str(exc))


def parse_param(model: Any, item: str) -> tuple[str, Any]:
    """One ``--param NAME=VALUE`` of ``model`` (a registered model) as (name, typed value)."""
    if "=" not in item:
        raise ParameterError(f"--param takes NAME=VALUE; got {item!r}")
    name, raw = (s.strip() for s in item.split("=", 1))
    names = model.params_type.names()
    if name not in names:
        raise ParameterError(f"unknown parameter {name!r} for model {model.name!r}; "
                             f"its parameters are: {', '.join(names)}")
    default = getattr(model.params_type(), name)
    try:
        if isinstance(default, bool):
            low = raw.lower()
            if low not in ("true", "false", "1", "0", "yes", "no", "on", "off"):
                raise ValueError
            return name, low in ("true", "1", "yes", "on")
        if isinstance(default, float):
            return name, float(raw)
        return name, raw
    except ValueError:
        raise ParameterError(f"parameter {name!r} of {model.name}: {raw!r} is not a valid "
                             f"{type(default).__name__}") from None


class OneLineErrors(click.Group):
    """A group whose errors are one line on stderr: ``Error: ... (see 'fibertab CMD -h')``.

    click prints a usage error as four lines (usage, a hint, a blank line, the message); the
    message alone says what was wrong and what is allowed, and the help is one command away.
    Exit codes stay click's: 2 for usage errors, 1 for other errors, 1 on Ctrl-C at a prompt.
    """

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None, complete_var: str | None = None,
             standalone_mode: bool = True, **extra: Any) -> Any:
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.UsageError as exc:
            where = exc.ctx.command_path if exc.ctx is not None else (prog_name or "fibertab")
            click.echo(f"Error: {exc.format_message()} (see '{where} -h')", err=True)
            sys.exit(exc.exit_code)
        except click.ClickException as exc:
            click.echo(f"Error: {exc.format_message()}", err=True)
            sys.exit(exc.exit_code)
        except click.Abort:
            click.echo("Aborted!", err=True)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


# --- optional dependencies ------------------------------------------------------------------------

def require(command: str, modules: Sequence[tuple[str, str]]) -> None:
    """Refuse at once, in one line, when a module the command needs is missing.

    ``modules`` are (import name, pip name) pairs. They are main dependencies of fibertab, so a
    missing one means an incomplete install; the message says what to install.
    """
    import importlib.util

    missing = [pip for name, pip in modules if importlib.util.find_spec(name) is None]
    if missing:
        raise click.ClickException(f"fibertab {command} needs {' and '.join(missing)}, which "
                                   f"{'is' if len(missing) == 1 else 'are'} not installed: "
                                   f"pip install {' '.join(missing)}")


# --- outputs --------------------------------------------------------------------------------------

def check_output(path: Path, force: bool, option: str = "-o", suffixes: Sequence[str] | None = None,
                 what: str = "", any_suffix: bool = False) -> Path:
    """Refuse an output before any work.

    What the file system holds is a runtime error (exit 1): a missing output folder, a folder
    where the file should be, an existing file without --force, a folder that cannot be written
    to (tried by creating and removing a file in it). What the command line says is a usage error
    (exit 2): with ``suffixes``, a name whose suffix says another format, unless --any-suffix.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise click.ClickException(f"cannot write '{path}': it is a folder")
    if not folder.is_dir():
        raise click.ClickException(f"cannot write '{path}': the output folder '{folder}' does not exist")
    if suffixes is not None and path.suffix.lower() not in suffixes and not any_suffix:
        raise click.UsageError(f"{option} '{path}': {what or 'the file'} is {' or '.join(suffixes)}, but the name ends in "
                               f"'{path.suffix or '(nothing)'}'; rename it, or give --any-suffix to write it anyway")
    if path.exists() and not force:
        raise click.ClickException(f"'{path}' exists; give --force to replace it")
    try:
        fd, probe = tempfile.mkstemp(prefix=".fibertab-probe-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise click.ClickException(f"cannot write '{path}': {exc.strerror or exc}") from None
    return path


def plural(n: int, noun: str, nouns: str | None = None) -> str:
    """``1 table``, ``2 tables``, ``0 tables``."""
    return f"{n} {noun if n == 1 else (nouns or noun + 's')}"


#: the option that lets an output's name end in another suffix than its format's (export, render, plot)
any_suffix_option = click.option("--any-suffix", is_flag=True,
                                  help="Write the output although its name does not end in its format's suffix.")


# --- sizes ----------------------------------------------------------------------------------------

def available_memory() -> int | None:
    """Bytes of memory available to a new allocation: MemAvailable of /proc/meminfo, else the free pages."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def gib(n: float) -> str:
    return f"{n / GiB:.2f} GiB" if n >= 0.01 * GiB else f"{n / (1 << 20):.1f} MiB"


def check_size(needed: int, what: str, hint: str, force_size: bool, available: int | None = None) -> None:
    """Refuse, in one line, work whose peak memory ``needed`` exceeds the memory available (unless --force-size)."""
    available = available_memory() if available is None else available
    if force_size or available is None or needed <= available:
        return
    raise click.ClickException(f"{what} needs about {gib(needed)} of memory, but {gib(available)} is available; "
                               f"{hint}, or give --force-size to try anyway")


# --- progress -------------------------------------------------------------------------------------

class Phases:
    """One progress bar on stderr per phase of the work (one line each if stderr is a log); --quiet: none."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.bar: Any = None
        self.label = ""

    def start(self, label: str, total: int | None = None) -> Callable[[int], None]:
        """Close the running phase and start the next; returns its step callback."""
        self.close()
        self.label, self.t0 = label, time.perf_counter()
        if self.quiet:
            return lambda n: None
        if not sys.stderr.isatty():
            click.echo(f"{label}: {total} ..." if total is not None else f"{label} ...", err=True)
            return lambda n: None
        if total is None:  # work of unknown length: the seconds so far, once a second
            self._ticker = _Ticker(label)
            return lambda n: None
        self.bar = click.progressbar(length=total, label=label, file=sys.stderr, show_eta=True, show_percent=True)
        self.bar.__enter__()
        return self.bar.update

    def close(self, failed: bool = False) -> None:
        if getattr(self, "_ticker", None) is not None:
            self._ticker.stop()
            self._ticker = None
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None
        if self.label and not self.quiet and not failed:
            click.echo(f"{self.label}: done in {time.perf_counter() - self.t0:.1f} s", err=True)
        self.label = ""

    def run(self, label: str, work: Callable[[], Any]) -> Any:
        """Do ``work()`` as one phase of unknown length (a ticking line on a terminal)."""
        self.start(label)
        try:
            out = work()
        except BaseException:
            self.close(failed=True)
            raise
        self.close()
        return out

    def __enter__(self) -> "Phases":
        return self

    def __exit__(self, exc_type: Any, *rest: Any) -> None:
        self.close(failed=exc_type is not None)


class _Ticker:
    """``label ... 12 s`` on a terminal's stderr, rewritten once a second from a daemon thread."""

    def __init__(self, label: str) -> None:
        import threading

        self.label, self.t0 = label, time.perf_counter()
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._tick, daemon=True)
        self.thread.start()

    def _tick(self) -> None:
        while not self.done.wait(1.0):
            sys.stderr.write(f"\r{self.label} ... {time.perf_counter() - self.t0:.0f} s")
            sys.stderr.flush()

    def stop(self) -> None:
        self.done.set()
        self.thread.join()
        sys.stderr.write("\r\033[K")
        sys.stderr.flush()
