"""Input checks shared by the public functions and the command-line scripts: one place, one message style.

Every check raises ``ValueError`` naming the argument, what was expected and what was received.
Shape and dtype checks read only tensor metadata; :func:`check_finite` reads values (a host sync on
CUDA), so hot loops call it once at their entry, never per step.

The command-line side: :class:`ArgumentParser` reports a bad option in one line, and :func:`run_cli` turns
a ``ValueError`` (bad input) or ``OSError`` (an unreadable or unwritable file) into a one-line message and a
non-zero exit status instead of a traceback.
"""

from __future__ import annotations

import argparse
import csv
import math
import numbers
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import torch

#: Exit status of a command given bad input (a bad option, file or value), as argparse uses.
EXIT_BAD_INPUT = 2
#: Exit status of a command that failed on the file system (permissions, disk full).
EXIT_OS_ERROR = 1
#: Exit status of a training run stopped by the divergence guard.
EXIT_DIVERGED = 3


def as_float_tensor(name: str, value, *, dtype=None, device=None) -> torch.Tensor:
    """Return ``value`` as a floating-point tensor, refusing integer, boolean and complex data.

    Python numbers and (nested) lists of them are converted (integers to the default float dtype); a
    tensor must already be floating point.
    """
    if isinstance(value, torch.Tensor):
        t = value
    else:
        try:
            t = torch.as_tensor(value)
        except (TypeError, ValueError, RuntimeError) as exc:
            raise ValueError(f"{name}: expected a real-valued tensor, got {type(value).__name__}") from exc
        if not t.is_floating_point() and not t.is_complex() and t.dtype != torch.bool:
            t = t.to(dtype or torch.get_default_dtype())
    if not t.is_floating_point():
        raise ValueError(f"{name}: expected a floating-point tensor, got dtype {t.dtype}")
    if dtype is not None or device is not None:
        t = t.to(dtype=dtype or t.dtype, device=device or t.device)
    return t


def check_last_dim(name: str, t: torch.Tensor, size: int, what: str = "") -> None:
    """Require ``t`` of shape (..., size)."""
    if t.ndim < 1 or t.shape[-1] != size:
        hint = f" ({what})" if what else ""
        raise ValueError(f"{name}: expected shape (..., {size}){hint}, got {tuple(t.shape)}")


class NonFiniteError(ValueError):
    """A ``ValueError`` for NaN/inf values (raised by :func:`check_finite`), so callers can tell it apart."""


def _values_known(t: torch.Tensor) -> bool:
    """False while torch.compile traces or inside torch.func transforms (vmap, grad, jacrev...), where a
    tensor's values cannot always be read."""
    if torch.compiler.is_compiling():
        return False
    wrapped = getattr(torch._C._functorch, "is_functorch_wrapped_tensor", None)
    return not (wrapped is not None and wrapped(t))


def check_finite(name: str, t: torch.Tensor) -> None:
    """Require every entry of ``t`` to be finite (no NaN, no inf).

    Skipped while torch.compile traces and inside ``torch.func`` transforms (``vmap``, ``jacrev``...),
    where values cannot always be read; the eager call that feeds them is checked instead.
    """
    if not _values_known(t):
        return
    if not bool(torch.isfinite(t).all()):
        bad = int((~torch.isfinite(t)).sum())
        raise NonFiniteError(f"{name}: expected finite values, got {bad} NaN/inf entr{'y' if bad == 1 else 'ies'}")


def _is_real_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    """Require a finite positive (or non-negative) scalar option (``bool`` is not a number here)."""
    ok = _is_real_number(value) and math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        need = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name}: expected a finite {need} number, got {value!r}")


def check_bool(name: str, value) -> None:
    """Require ``True`` or ``False`` (not a number or a tensor that would read as one)."""
    if not isinstance(value, bool):
        raise ValueError(f"{name}: expected True or False, got {value!r}")


def check_interval(name: str, value: float, low: float, high: float, *, open_low: bool = False,
                   open_high: bool = False) -> None:
    """Require a real scalar (not ``bool``) in the interval [low, high], open at the ends asked for.

    The message writes the interval as in mathematics, e.g. ``forgetting: expected a value in (0, 1], got 0.0``.
    """
    ok = (_is_real_number(value) and (value > low if open_low else value >= low)
          and (value < high if open_high else value <= high))
    if not ok:
        interval = f"{'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}"
        raise ValueError(f"{name}: expected a value in {interval}, got {value!r}")


def check_int(name: str, value, *, minimum: int = 1) -> int:
    """Require an integer (a Python or NumPy one, not ``bool``) of at least ``minimum`` (0 for a count that may be
    empty); returns it as an ``int``."""
    if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < minimum:
        need = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise ValueError(f"{name}: expected {need}, got {value!r}")
    return int(value)


def _csv_rows(path: Path, name: str) -> list[list[str]]:
    """The non-blank rows of a CSV text file (BOM tolerated); ``ValueError`` if it cannot be read as CSV text."""
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            return [row for row in csv.reader(fh) if any(cell.strip() for cell in row)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"{name}: cannot read {str(path)!r} as CSV text ({exc})") from exc


def suggest(name: str, choices: Sequence[str], *, what: str = "choices") -> str:
    """A hint for an unknown name: the close matches (``did you mean 'a', 'b'?``), else the first choices."""
    import difflib

    close = difflib.get_close_matches(name, list(choices), n=3, cutoff=0.5)
    if close:
        return "did you mean " + ", ".join(repr(c) for c in close) + "?"
    shown = ", ".join(list(choices)[:12]) + (", ..." if len(choices) > 12 else "")
    return f"{what}: {shown}"


def parse_finite(name: str, cell: str, text: str) -> float:
    """One comma-separated entry of an option as a finite number (``text``: the whole option, for the message)."""
    try:
        value = float(cell)
    except ValueError:
        raise ValueError(f"{name}: expected numbers, got {cell.strip()!r} in {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name}: expected finite numbers, got {cell.strip()!r} in {text!r}")
    return value


def read_csv_columns(path: str | Path, columns: Sequence[str], *, name: str = "csv") -> torch.Tensor:
    """Read the named numeric columns of a CSV file with a header row (extra columns are ignored).

    Args:
        path: the file.
        columns: header names to read, in the order wanted.
        name: what to call the file in error messages (e.g. the command-line option).

    Returns:
        (N, len(columns)) float64 tensor, N >= 1 rows, every entry finite.

    Raises:
        ValueError: a missing or unreadable file, no header, a missing column, no data rows, a short row, or
            a cell that is not a finite number (the message names the row and column).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{name}: no such file {str(path)!r}")
    rows = _csv_rows(path, name)
    if not rows:
        raise ValueError(f"{name}: {str(path)!r} is empty; expected a header {','.join(columns)} and data rows")
    header = [cell.strip() for cell in rows[0]]
    missing = [c for c in columns if c not in header]
    if missing:
        raise ValueError(
            f"{name}: {str(path)!r} lacks column(s) {', '.join(missing)}; expected a header with "
            f"{','.join(columns)}, got {','.join(header)!r}"
        )
    if len(rows) == 1:
        raise ValueError(f"{name}: {str(path)!r} has a header but no data rows")
    index = [header.index(c) for c in columns]
    values = []
    for line, row in enumerate(rows[1:], start=2):
        out = []
        for col, i in zip(columns, index, strict=True):
            if i >= len(row):
                raise ValueError(f"{name}: row {line} of {str(path)!r} has {len(row)} cells, no {col!r} value")
            cell = row[i].strip()
            try:
                v = float(cell)
            except ValueError:
                raise ValueError(
                    f"{name}: row {line}, column {col!r} of {str(path)!r}: expected a number, got {cell!r}"
                ) from None
            if not math.isfinite(v):
                raise ValueError(
                    f"{name}: row {line}, column {col!r} of {str(path)!r}: expected a finite number, got {cell!r}"
                )
            out.append(v)
        values.append(out)
    return torch.tensor(values, dtype=torch.float64)


def read_csv_text_column(path: str | Path, column: str, *, name: str = "csv") -> list[str] | None:
    """The stripped cells of one text column of a CSV file with a header row, or None if it has no such column.

    Raises:
        ValueError: an unreadable file, or a data row without the column or with an empty cell there.
    """
    rows = _csv_rows(Path(path), name)
    if not rows:
        return None
    header = [cell.strip() for cell in rows[0]]
    if column not in header:
        return None
    i = header.index(column)
    out = []
    for line, row in enumerate(rows[1:], start=2):
        cell = row[i].strip() if i < len(row) else ""
        if not cell:
            raise ValueError(f"{name}: row {line} of {str(path)!r} has no {column!r} value")
        out.append(cell)
    return out


def parse_floats(name: str, text: str, count: int) -> list[float]:
    """Parse ``count`` comma-separated finite numbers (a command-line option such as ``--start 0,10,60,30``)."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != count:
        raise ValueError(f"{name}: expected {count} comma-separated numbers, got {len(parts)} in {text!r}")
    return [parse_finite(name, p, text) for p in parts]


class ArgumentParser(argparse.ArgumentParser):
    """An ``argparse.ArgumentParser`` whose usage errors are one line (``prog: error: ...``), exit status 2."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see --help)\n")


def run_cli(main: Callable[[list[str] | None], int], prog: str, argv: list[str] | None = None) -> int:
    """Run a script's ``main(argv)``; bad input becomes a one-line message on stderr and a non-zero status.

    ``ValueError`` → :data:`EXIT_BAD_INPUT`, ``OSError`` → :data:`EXIT_OS_ERROR`, Ctrl-C → 130. Other
    exceptions are bugs and keep their traceback.
    """
    try:
        return main(argv)
    except ValueError as exc:
        print(f"{prog}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"{prog}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_OS_ERROR
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__
