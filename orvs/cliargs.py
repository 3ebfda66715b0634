"""The command-line convention every `orvs` group follows, in one place.

- :class:`Parser` (the class of every parser under `orvs`): help shows defaults
  (:class:`HelpFormatter`), and an argparse error is one line,
  ``orvs: error: <command>: <what>``, exit code 2.
- :func:`add_json` / :func:`emit`: ``--json [PATH]`` on every command that computes
  figures; no value = the JSON on stdout instead of the text, a PATH = the text on
  stdout and the JSON written atomically to PATH. A directory, a path not ending in
  ``.json`` or an unwritable parent is refused while parsing, before any work.
- :func:`add_progress` / :func:`progress`: one option, ``--no-progress``; a tqdm bar
  on stderr when stderr is a terminal, a line every 10 % when it is redirected
  (a log reads cleanly), nothing with ``--no-progress``.
- Validators for argparse's ``type=``: each refuses a bad value with one line
  naming what was expected, at parse time (so before any work starts). Each
  carries a ``kind`` attribute the CLI-convention test uses to feed it bad input.

Adding an option or a command: give every argument ``help=`` and a ``type=`` from
here (never bare ``float``: it lets NaN through; never bare ``Path``: it accepts a
directory), check what needs two options or a file's contents at the top of the
command and raise :class:`orvs.errors.OrvsError` before any work, and print through
:func:`emit`. tests/test_cli_convention.py finds new commands by itself and feeds
each validator its bad inputs.

May import: the standard library only at import time (tqdm and numpy lazily), so
every package may use it (it sits in `orvs`, the leftmost layer).
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, NoReturn, TypeVar

from orvs import atomic

PROGRESS_OPTION = "--no-progress"


# ---- parser and help --------------------------------------------------------------


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Defaults shown, except where there is nothing to show (None, False, an
    empty list) or the help already says it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        d = action.default
        if (
            "%(default)" in text
            or "default" in text.lower()
            or d is None
            or d is False
            or d == []
            or d is argparse.SUPPRESS
            or isinstance(action, argparse._HelpAction | argparse._VersionAction)
        ):
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            if isinstance(d, list | tuple):
                return text + " (default: " + " ".join(str(v) for v in d) + ")"
            return text + " (default: %(default)s)"
        return text


class RawHelpFormatter(argparse.RawDescriptionHelpFormatter, HelpFormatter):
    """:class:`HelpFormatter` that keeps a description's own line breaks (a
    module docstring used as the description)."""


class Parser(argparse.ArgumentParser):
    """The parser of `orvs` and, through ``add_subparsers``, of every group and
    command under it: defaults in help, one-line errors, exit code 2."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        where = self.prog.removeprefix("orvs").strip()
        msg = " ".join(message.split())
        self.exit(
            2, f"orvs: error: {where + ': ' if where else ''}{msg} (see {self.prog} --help)\n"
        )


# ---- validators (argparse type=) ----------------------------------------------------


_V = TypeVar("_V", bound=Callable[[str], Any])


def _kind(kind: str, **attrs: Any) -> Callable[[_V], _V]:
    """Tag a validator with what it checks (``kind`` and its bounds or choices),
    so the convention test knows which bad inputs to feed it."""

    def deco(fn: _V) -> _V:
        setattr(fn, "kind", kind)  # noqa: B010 - an attribute on a function
        for k, v in attrs.items():
            setattr(fn, k, v)
        return fn

    return deco


def _float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


@_kind("float")
def finite_float(text: str) -> float:
    """A finite float (NaN and inf refused)."""
    return _float(text)


def float_range(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> Callable[[str], float]:
    """A finite float in [lo, hi] (open ends with lo_open / hi_open)."""
    u = f" {unit}" if unit else ""

    def bounds() -> str:
        parts = []
        if lo is not None:
            parts.append(f"{'>' if lo_open else '>='} {lo:g}{u}")
        if hi is not None:
            parts.append(f"{'<' if hi_open else '<='} {hi:g}{u}")
        return " and ".join(parts)

    @_kind("float", lo=lo, hi=hi)
    def check(text: str) -> float:
        v = _float(text)
        if (lo is not None and (v < lo or (lo_open and v == lo))) or (
            hi is not None and (v > hi or (hi_open and v == hi))
        ):
            raise argparse.ArgumentTypeError(f"expected {bounds()}, got {text}{u}")
        return v

    check.__name__ = "number"
    return check


def positive_float(unit: str = "") -> Callable[[str], float]:
    """A finite float > 0."""
    return float_range(0.0, lo_open=True, unit=unit)


def int_range(lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    """An integer in [lo, hi]."""

    @_kind("int", lo=lo, hi=hi)
    def check(text: str) -> int:
        try:
            v = int(text, 0) if text.lower().startswith(("0x", "0o", "0b")) else int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            want = " and ".join(
                s
                for s in (
                    f">= {lo}" if lo is not None else "",
                    f"<= {hi}" if hi is not None else "",
                )
                if s
            )
            raise argparse.ArgumentTypeError(f"expected an integer {want}, got {v}")
        return v

    check.__name__ = "integer"
    return check


@_kind("list")
def number_list(text: str) -> list[float]:
    """Comma-separated finite numbers, at least one: ``0.2,0.4,0.7``."""
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")
    out = []
    for s in items:
        try:
            out.append(_float(s))
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(
                f"expected comma-separated finite numbers, got {s!r} in {text!r}"
            ) from None
    return out


def choice_list(choices: Iterable[str]) -> Callable[[str], list[str]]:
    """Comma-separated names, each one of ``choices`` (listed in the error, with
    the nearest as a hint)."""
    names = list(choices)

    @_kind("choices", choices=names)
    def check(text: str) -> list[str]:
        items = [s.strip() for s in text.split(",") if s.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"expected one or more of {', '.join(names)}")
        for s in items:
            if s not in names:
                near = difflib.get_close_matches(s, names, n=1)
                hint = f" (did you mean {near[0]}?)" if near else ""
                raise argparse.ArgumentTypeError(f"{s!r} is not one of {', '.join(names)}{hint}")
        return items

    check.__name__ = "names"
    return check


@_kind("file")
def existing_file(text: str) -> Path:
    """An existing file (not a directory); a device or pty counts as a file."""
    p = Path(text)
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: is a directory, expected a file")
    if not p.exists():
        raise argparse.ArgumentTypeError(f"{text}: no such file")
    if not os.access(p, os.R_OK):
        raise argparse.ArgumentTypeError(f"{text}: not readable")
    return p


TEXT_CHECK_BYTES = 16 << 20  # a config, plan, record or figures file is far smaller


@_kind("file", text=True)
def text_file(text: str) -> Path:
    """An existing UTF-8 text file (a TOML or JSON input): a binary file given by
    mistake is refused here, with the byte, not by the loader's decoder."""
    p = existing_file(text)
    try:
        with open(p, "rb") as fh:
            data = fh.read(TEXT_CHECK_BYTES)
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{text}: {exc.strerror}") from None
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(data) - 4:  # not a character cut by the read limit
            raise argparse.ArgumentTypeError(
                f"{text}: byte {exc.start}: not UTF-8 text (expected a TOML/JSON file)"
            ) from None
    return p


@_kind("file")
def device(text: str) -> str:
    """A serial device or pty (an existing path, not a directory), or a pymavlink
    connection string with a scheme (``udp:HOST:PORT``, ``tcp:HOST:PORT``)."""
    if ":" in text and not Path(text).exists():
        return text
    p = Path(text)
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: is a directory, expected a serial device")
    if not p.exists():
        raise argparse.ArgumentTypeError(f"{text}: no such device")
    return text


@_kind("dir")
def existing_dir(text: str) -> Path:
    """An existing directory (a folder another command wrote)."""
    p = Path(text)
    if not p.exists():
        raise argparse.ArgumentTypeError(f"{text}: no such directory")
    if not p.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: is a file, expected a directory")
    return p


def _creatable(p: Path, text: str) -> None:
    """The nearest existing ancestor is a writable directory (missing parents are
    created when the output is written)."""
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text}: cannot write into {parent}")


def output_file(*exts: str) -> Callable[[str], Path]:
    """A file to write: not a directory, a writable place, one of ``exts``
    (e.g. ``".png", ".svg"``; none given = any)."""
    want = tuple(e.lower() for e in exts)

    @_kind("out", exts=want)
    def check(text: str) -> Path:
        p = Path(text)
        if p.is_dir() or text.endswith(("/", os.sep)):
            raise argparse.ArgumentTypeError(f"{text}: is a directory, expected a file path")
        if want and p.suffix.lower() not in want:
            raise argparse.ArgumentTypeError(
                f"{text}: expected a {' or '.join(want)} file, got {p.suffix or 'no extension'}"
            )
        _creatable(p, text)
        return p

    check.__name__ = "path"
    return check


@_kind("outdir")
def output_dir(text: str) -> Path:
    """A folder to write into: an existing directory or one that can be created
    (not an existing file)."""
    p = Path(text)
    if p.exists() and not p.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: exists and is not a directory")
    if not p.exists():
        _creatable(p, text)
    elif not os.access(p, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text}: cannot write into this directory")
    return p


# ---- --json [PATH] ------------------------------------------------------------------

JSON_STDOUT = "-"


@_kind("json")
def json_output(text: str) -> str:
    """``-`` (stdout) or a writable ``.json`` path (so ``--json LOG`` cannot
    overwrite a log given after it)."""
    if text == JSON_STDOUT:
        return text
    return str(output_file(".json")(text))


def add_json(parser: argparse.ArgumentParser, what: str = "the figures") -> None:
    """``--json [PATH]``: {what} as JSON on stdout instead of the text, or into
    PATH (written atomically) beside the text."""
    parser.add_argument(
        "--json",
        nargs="?",
        const=JSON_STDOUT,
        default=None,
        type=json_output,
        metavar="PATH",
        help=f"{what} as JSON: on stdout instead of the text (no PATH), or written to PATH "
        "(.json, atomically) with the text on stdout",
    )


def text_wanted(args: argparse.Namespace) -> bool:
    """False when the JSON takes stdout (``--json`` without a path)."""
    return getattr(args, "json", None) != JSON_STDOUT


def jsonable(obj: Any) -> Any:
    """numpy to Python, Path to str, NaN/inf to null (JSON has no NaN)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, bool | int | str) or obj is None:
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "tolist"):  # numpy scalar or array
        return jsonable(obj.tolist())
    return str(obj)


def dumps(obj: Any) -> str:
    return json.dumps(jsonable(obj), indent=1, allow_nan=False)


def emit_json(args: argparse.Namespace, obj: Any) -> None:
    """The ``--json`` output: stdout, a file, or nothing without ``--json``."""
    dest = getattr(args, "json", None)
    if dest is None:
        return
    text = dumps(obj) + "\n"
    if dest == JSON_STDOUT:
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        atomic.write_text(Path(dest), text)
        print(f"wrote {dest}", file=sys.stderr)


def emit(args: argparse.Namespace, obj: Any, text: str | Callable[[], str] | None) -> None:
    """The text on stdout (unless the JSON takes it), then the JSON."""
    if text is not None and text_wanted(args):
        print(text() if callable(text) else text, flush=True)
    emit_json(args, obj)


# ---- progress ---------------------------------------------------------------------


def add_progress(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        PROGRESS_OPTION,
        action="store_true",
        help="no progress on stderr (default: a bar when stderr is a terminal; the "
        "calibration also logs a line per 10 %% when it is not)",
    )


def progress_wanted(args: argparse.Namespace) -> bool:
    """Progress asked for (not ``--no-progress``); where it goes is :func:`progress`'s."""
    return not getattr(args, "no_progress", False)


def bars_wanted(args: argparse.Namespace) -> bool:
    """For code that draws its own tqdm bar: progress asked for and stderr a terminal."""
    return progress_wanted(args) and sys.stderr.isatty()


class _Quiet:
    """The no-progress bar: tqdm's interface, does nothing."""

    def __init__(self, iterable: Iterable[Any] | None = None) -> None:
        self._it = iterable
        self.n = 0

    def __iter__(self) -> Iterator[Any]:
        return iter(self._it if self._it is not None else ())

    def update(self, n: float = 1) -> None:
        self.n += int(n)

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        pass

    def set_postfix(self, *args: Any, **kwargs: Any) -> None:
        pass

    def set_description(self, desc: str | None = None, refresh: bool = True) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> _Quiet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Lines(_Quiet):
    """Progress for a redirected stderr: one line per 10 % of the total (and one
    at the end), so a log shows the work moving without a bar's redraws."""

    STEP = 0.1

    def __init__(
        self,
        iterable: Iterable[Any] | None,
        total: float | None,
        desc: str,
        unit: str,
        initial: float = 0,
    ) -> None:
        super().__init__(iterable)
        self.n = initial  # type: ignore[assignment]
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)  # type: ignore[arg-type]
        self.total, self.desc, self.unit = total, desc, unit
        self._next = self.STEP
        while total and self._next * total <= initial:
            self._next += self.STEP
        self._n0 = initial
        self._t0 = time.monotonic()
        self._closed = False
        self._postfix = ""

    def __iter__(self) -> Iterator[Any]:
        for x in super().__iter__():
            yield x
            self.update(1)
        self.close()

    def _line(self) -> None:
        el = time.monotonic() - self._t0
        scale, unit = (1e-6, "MB") if self.unit == "B" else (1.0, self.unit)
        n = f"{self.n * scale:.3g}" if scale != 1.0 else f"{self.n:g}"
        of = (
            ("/" + (f"{self.total * scale:.3g}" if scale != 1.0 else f"{self.total:g}"))
            if self.total
            else ""
        )
        pct = f" ({100 * self.n / self.total:.0f} %)" if self.total else ""
        post = f" {self._postfix}" if self._postfix else ""
        print(
            f"{self.desc}: {n}{of} {unit}{pct}, {el:.0f} s{post}",
            file=sys.stderr,
            flush=True,
        )

    def update(self, n: float = 1) -> None:
        self.n += n  # type: ignore[assignment]
        if self.total and self.n >= self._next * self.total and self.n < self.total:
            self._line()
            while self._next * self.total <= self.n:
                self._next += self.STEP

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        self._postfix = s

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            if self.n > self._n0:
                self._line()


def progress(
    iterable: Iterable[Any] | None = None,
    *,
    total: float | None = None,
    desc: str = "",
    unit: str = "it",
    initial: float = 0,
    enabled: bool = True,
    **tqdm_kwargs: Any,
) -> Any:
    """A progress bar with tqdm's interface (update, set_postfix_str, close,
    iteration): tqdm on stderr when stderr is a terminal, a line per 10 % when
    it is not, nothing when not ``enabled``."""
    if not enabled:
        return _Quiet(iterable)
    if sys.stderr.isatty():
        from tqdm import tqdm

        tqdm_kwargs.setdefault("leave", False)
        tqdm_kwargs.setdefault("mininterval", 0.25)
        return tqdm(
            iterable,
            total=total,
            desc=desc,
            unit=unit,
            initial=initial,
            file=sys.stderr,
            **tqdm_kwargs,
        )
    return _Lines(iterable, total, desc, unit, initial)


# ---- version ----------------------------------------------------------------------


class _VersionAction(argparse.Action):
    """``--version``, looked up only when asked (importlib.metadata costs ~10 ms,
    paid by every command otherwise)."""

    def __init__(self, option_strings: Sequence[str], dest: str, help: str | None = None) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help=help)

    def __call__(self, parser: argparse.ArgumentParser, *_args: Any, **_kw: Any) -> None:
        print(f"{parser.prog} {version()}")
        parser.exit()


def add_version(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--version", action=_VersionAction, help="print the version and exit")


def version() -> str:
    """The installed distribution's version, else the package's ``__version__``
    (a source tree that was never installed)."""
    from importlib import metadata

    try:
        return metadata.version("orvs")
    except metadata.PackageNotFoundError:
        from orvs import __version__

        return __version__
