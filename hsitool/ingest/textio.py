"""Bounded-memory reading of delimited text files in blocks, with exact line numbers for errors.

A file is read in blocks of about ``block_bytes`` that end on a line boundary; each block is parsed
by pyarrow's (multi-threaded) CSV reader into typed columns. When pyarrow rejects a block, the
block is re-examined line by line in Python to name the first bad line and field; under the
``skip`` policy the bad lines are removed, counted by reason and the block parsed again. So the
common path runs at pyarrow's speed, and errors still name file, line and field.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv

from hsitool.errors import InputError

__all__ = [
    "MAX_LINE_BYTES",
    "Block",
    "all_numbers",
    "check_text_input",
    "is_number",
    "iter_blocks",
    "time_order_mask",
]

DEFAULT_BLOCK_BYTES = 16 * 1024 * 1024
#: the longest line read [bytes]: wide THÖR / THÖR-MAGNI rows are tens of kB; a longer one is
#: not a line of a log, and reading it whole would take its size in memory (and pyarrow a
#: column per field)
MAX_LINE_BYTES = 4 * 1024 * 1024
WHITESPACE = "whitespace"

_WS_EDGES = re.compile(rb"(?m)^[ \t]+|[ \t]+$")
_WS_RUNS = re.compile(rb"[ \t]+")


@dataclass
class Block:
    """One parsed block: typed columns plus what is needed to name lines in errors."""

    path: Path
    table: pa.Table
    first_line: int
    raw: bytes
    lines: list[int] | None = None
    bad: Counter[str] = field(default_factory=Counter)

    def line_of_row(self, row: int) -> int:
        """1-based file line of the block's data row ``row`` (computed on demand, error path)."""
        seen = -1
        for i, text in enumerate(self.raw.split(b"\n")):
            if not text.strip(b"\r"):
                continue
            seen += 1
            if seen == row:
                return self.lines[i] if self.lines is not None else self.first_line + i
        return self.first_line + self.raw.count(b"\n")


def _too_long(path: Path, line: int) -> InputError:
    return InputError(
        path,
        f"a line longer than {MAX_LINE_BYTES >> 20} MiB: not a text log of lines "
        "(a binary file, or newlines lost?)",
        line=line,
    )


def check_text_input(path: str | Path, *, head_lines: int = 256) -> None:
    """Refuse, before any parsing, a text input that is not a regular file (a FIFO or device
    is read for ever) or whose first ``head_lines`` lines (the header parsers read) hold one
    longer than :data:`MAX_LINE_BYTES`."""
    from hsitool.errors import not_a_file

    p = Path(path)
    if not p.is_file():
        raise not_a_file(p)
    with open(p, "rb") as fh:
        for number in range(1, head_lines + 1):
            raw = fh.readline(MAX_LINE_BYTES + 1)
            if not raw:
                return
            if len(raw) > MAX_LINE_BYTES:
                raise _too_long(p, number)


def _read_lines_blocks(
    path: Path, start_offset: int, block_bytes: int, first_line: int = 1
) -> Iterator[tuple[bytes, int]]:
    """Yield (block ending on a line boundary, bytes consumed) from ``start_offset``; a line
    longer than :data:`MAX_LINE_BYTES` is an :class:`InputError` (memory stays bounded)."""
    line = first_line
    with open(path, "rb") as fh:
        fh.seek(start_offset)
        carry = b""
        while True:
            data = fh.read(block_bytes)
            if not data:
                if carry:
                    yield carry, len(carry)
                return
            buf = carry + data if carry else data
            cut = buf.rfind(b"\n")
            if cut < 0:
                if len(buf) > MAX_LINE_BYTES:
                    raise _too_long(path, line)
                carry = buf
                continue
            carry = buf[cut + 1 :]
            if len(carry) > MAX_LINE_BYTES:
                raise _too_long(path, line + buf.count(b"\n", 0, cut + 1))
            line += buf.count(b"\n", 0, cut + 1)
            yield buf[: cut + 1], cut + 1


_ONE_VALUE_READ = pcsv.ReadOptions(column_names=["v"], use_threads=False)
_ONE_VALUE_PARSE = pcsv.ParseOptions(delimiter="\x1f", quote_char=False, ignore_empty_lines=False)


def _converts(values: Sequence[str], dtype: pa.DataType) -> bool:
    """Whether pyarrow's CSV conversion (its grammar and null set) accepts all ``values``."""
    if any("\n" in v or "\r" in v for v in values):
        return False
    buf = ("\n".join(values) + "\n").encode("utf-8")
    try:
        pcsv.read_csv(
            pa.py_buffer(buf),
            read_options=_ONE_VALUE_READ,
            parse_options=_ONE_VALUE_PARSE,
            convert_options=pcsv.ConvertOptions(column_types={"v": dtype}),
        )
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return False
    return True


def is_number(text: str) -> bool:
    """Whether ``text`` is a number in pyarrow's CSV grammar (``1_000`` and ``None`` are not)."""
    return bool(text.strip()) and _converts([text], pa.float64())


def all_numbers(texts: Sequence[str]) -> bool:
    """Whether every one of ``texts`` is a number (:func:`is_number`), in one pyarrow call
    (a call per field made a 400 000-field line take minutes)."""
    return all(t.strip() for t in texts) and _converts(list(texts), pa.float64())


def _rejected(values: Sequence[str], dtype: pa.DataType, first_only: bool) -> list[int]:
    """Indices of the values pyarrow's CSV conversion rejects (bisection: exact, few calls)."""
    out: list[int] = []
    todo = [(0, len(values))]
    while todo:
        lo, hi = todo.pop()
        if hi <= lo or _converts(values[lo:hi], dtype):
            continue
        if hi - lo == 1:
            out.append(lo)
            if first_only:
                return out
            continue
        mid = (lo + hi) // 2
        todo += [(mid, hi), (lo, mid)]  # the first half is examined first
    return sorted(out)


Bad = tuple[int, str, str, str]  # (file line, reason, field, message)


def _decodable(raw: bytes, first_line: int, name: str) -> tuple[list[Bad], list[int], list[bytes]]:
    """(undecodable lines, file line of each other non-empty line, those lines)."""
    out: list[Bad] = []
    rows: list[int] = []  # file line of each non-empty line, in order (= pyarrow's rows)
    text_lines: list[bytes] = []
    for i, data in enumerate(raw.split(b"\n")):
        text = data.rstrip(b"\r")
        if not text:
            continue
        try:
            text.decode("utf-8")
        except UnicodeDecodeError:
            out.append((first_line + i, "undecodable_line", name, "not UTF-8 text"))
            continue
        rows.append(first_line + i)
        text_lines.append(data)
    return out, rows, text_lines


def _as_text(
    text_lines: list[bytes], names: Sequence[str], parse_opts: pcsv.ParseOptions
) -> tuple[pa.Table, dict[int, tuple[int, int]]]:
    """The lines parsed as text, and the rows with a wrong field count (expected, actual)."""
    structural: dict[int, tuple[int, int]] = {}

    def invalid(row: pcsv.InvalidRow) -> str:
        structural[row.number - 1] = (row.expected_columns, row.actual_columns)
        return "skip"

    joined = b"\n".join(text_lines)
    table = pcsv.read_csv(
        pa.py_buffer(joined),
        read_options=pcsv.ReadOptions(
            column_names=list(names), use_threads=False, block_size=max(1 << 20, len(joined) + 1)
        ),
        parse_options=pcsv.ParseOptions(
            delimiter=parse_opts.delimiter,
            quote_char=parse_opts.quote_char,
            invalid_row_handler=invalid,
        ),
        convert_options=pcsv.ConvertOptions(
            column_types=dict.fromkeys(names, pa.string()), strings_can_be_null=False
        ),
    )
    return table, structural


def _diagnose(
    raw: bytes,
    first_line: int,
    names: Sequence[str],
    types: dict[str, pa.DataType],
    parse_opts: pcsv.ParseOptions,
    first_only: bool,
) -> list[Bad]:
    """Find bad lines: (line, reason, field, message) for each, in file order.

    The judge is pyarrow itself: the lines are parsed as text (field counts, quoting as
    pyarrow sees them), then each numeric column's values are converted by pyarrow's CSV
    reader, bisecting to the rejected ones; so a line is bad exactly when pyarrow rejects it.
    """
    out, rows, text_lines = _decodable(raw, first_line, names[0])
    if not text_lines:  # every line undecodable: nothing for pyarrow to judge
        return out
    table, structural = _as_text(text_lines, names, parse_opts)
    for idx, (expected, actual) in structural.items():
        kind = "truncated_line" if actual < expected else "extra_fields"
        missing = names[min(actual, len(names) - 1)]
        # a bare CR inside a line is a line end to pyarrow: its rows may outnumber ours
        line = rows[idx] if 0 <= idx < len(rows) else rows[-1]
        out.append((line, kind, missing, f"expected {expected} fields, found {actual}"))
    good_rows = [r for i, r in enumerate(rows) if i not in structural]
    return sorted(out + _non_numeric(table, types, good_rows, first_only))


def _non_numeric(
    table: pa.Table, types: dict[str, pa.DataType], rows: list[int], first_only: bool
) -> list[Bad]:
    """The lines (``rows``: file line of each row of ``table``) whose value of a numeric column
    pyarrow rejects, one entry per line (its first such column)."""
    out: list[Bad] = []
    seen: set[int] = set()
    for name in table.column_names:
        dtype = types.get(name)
        if dtype is None or not (pa.types.is_floating(dtype) or pa.types.is_integer(dtype)):
            continue
        values = table.column(name).to_pylist()
        for i in _rejected(values, dtype, first_only):
            if i >= len(rows) or rows[i] in seen:
                continue
            seen.add(rows[i])
            what = "an integer" if pa.types.is_integer(dtype) else "a number"
            out.append((rows[i], "non_numeric", name, f"not {what}: {values[i][:40]!r}"))
    return out


def _parse_block(
    raw: bytes,
    read_opts: pcsv.ReadOptions,
    parse_opts: pcsv.ParseOptions,
    conv_opts: pcsv.ConvertOptions,
) -> pa.Table:
    """pyarrow's CSV parse of one block; a line longer than pyarrow's 1 MiB parse block (a huge
    field) is parsed again with one parse block for the whole read block."""
    try:
        return pcsv.read_csv(
            pa.py_buffer(raw),
            read_options=read_opts,
            parse_options=parse_opts,
            convert_options=conv_opts,
        )
    except pa.ArrowInvalid as err:
        if "straddl" not in str(err):
            raise
    whole = pcsv.ReadOptions(
        column_names=read_opts.column_names, use_threads=False, block_size=len(raw) + 1
    )
    return pcsv.read_csv(
        pa.py_buffer(raw), read_options=whole, parse_options=parse_opts, convert_options=conv_opts
    )


def _without_cut_line(
    path: Path, raw: bytes, last_line: int, on_bad: str
) -> tuple[bytes, dict[str, int]]:
    """The file's last block without a last line that has no line end (a file cut short ends
    inside a line, and ``0.0728`` cut to ``0.07`` still parses): an error naming the line with
    ``on_bad="error"``, else dropped and counted as ``unterminated_last_line``."""
    if raw.endswith(b"\n"):
        return raw, {}
    start = raw.rfind(b"\n") + 1
    if not raw[start:].strip():
        return raw, {}
    if on_bad == "error":
        raise InputError(
            path,
            "the last line has no line end: the file may be cut short (a complete file ends "
            "its last line; --on-bad skip drops that line)",
            line=last_line,
        )
    return raw[:start], {"unterminated_last_line": 1}


def iter_blocks(
    path: Path,
    *,
    names: Sequence[str],
    types: dict[str, pa.DataType],
    include: Sequence[str],
    delimiter: str,
    start_offset: int,
    first_line: int,
    on_bad: str,
    block_bytes: int = DEFAULT_BLOCK_BYTES,
    advance: Callable[[int], None] | None = None,
    quoting: bool = False,
) -> Iterator[Block]:
    """Parse ``path`` from byte ``start_offset`` (= line ``first_line``) in bounded blocks.

    ``names`` are all columns of a line in order, ``include`` those to keep, ``types`` their
    Arrow types; ``delimiter`` is one character or ``"whitespace"`` (runs of blanks, leading and
    trailing blanks ignored, as in ETH/UCY ``obsmat.txt``); ``quoting`` honours ``"`` quotes
    (off for the numeric raw formats, which is faster).
    """
    whitespace = delimiter == WHITESPACE
    delim = "," if whitespace else delimiter
    parser = _BlockParser(
        path=path,
        names=names,
        types={k: v for k, v in types.items() if k in include},
        on_bad=on_bad,
        read_opts=pcsv.ReadOptions(column_names=list(names), use_threads=True),
        parse_opts=pcsv.ParseOptions(delimiter=delim, quote_char='"' if quoting else False),
        conv_opts=pcsv.ConvertOptions(
            column_types={k: v for k, v in types.items() if k in include},
            include_columns=list(include),
            strings_can_be_null=False,
        ),
    )
    empty = pa.table({n: pa.array([], type=types.get(n, pa.string())) for n in include})
    line = first_line
    blocks = _read_lines_blocks(path, start_offset, max(block_bytes, 1024), first_line)
    for raw, consumed in blocks:
        n_lines = raw.count(b"\n") + (0 if raw.endswith(b"\n") else 1)
        raw, cut = _without_cut_line(path, raw, line + n_lines - 1, on_bad)
        if whitespace:
            raw = _WS_RUNS.sub(b",", _WS_EDGES.sub(b"", raw.replace(b"\r", b"")))
        block = Block(path=path, table=empty, first_line=line, raw=raw)
        block.bad.update(cut)
        parser.parse(block)
        yield block
        line += n_lines
        if advance is not None:
            advance(consumed)


@dataclass(frozen=True)
class _BlockParser:
    """pyarrow's parse of the blocks of one file; bad lines named (``on_bad="error"``) or
    removed and counted by reason (``skip``)."""

    path: Path
    names: Sequence[str]
    types: dict[str, pa.DataType]  # of the included columns
    on_bad: str
    read_opts: pcsv.ReadOptions
    parse_opts: pcsv.ParseOptions
    conv_opts: pcsv.ConvertOptions

    def _table(self, raw: bytes) -> pa.Table:
        return _parse_block(raw, self.read_opts, self.parse_opts, self.conv_opts)

    def parse(self, block: Block) -> None:
        """``block.table`` from ``block.raw`` (left empty for a block of blank lines)."""
        try:
            if block.raw.strip():
                block.table = self._table(block.raw)
            return
        except (pa.ArrowInvalid, pa.ArrowTypeError) as err:
            self._drop_bad_lines(block, err)
        try:
            if block.raw.strip():
                block.table = self._table(block.raw)
        except (pa.ArrowInvalid, pa.ArrowTypeError) as err2:
            raise InputError(self.path, f"cannot parse ({err2})", line=block.first_line) from err2

    def _drop_bad_lines(self, block: Block, err: Exception) -> None:
        """The lines pyarrow rejects: the first raises with ``error``; with ``skip`` they are
        removed from ``block.raw`` (``block.lines`` keeps the file lines of the others)."""
        line, raw = block.first_line, block.raw
        first_only = self.on_bad == "error"
        bad = _diagnose(raw, line, self.names, self.types, self.parse_opts, first_only=first_only)
        if not bad:
            raise InputError(self.path, f"cannot parse ({err})", line=line) from err
        if self.on_bad == "error":
            bad_line, _reason, fname, msg = bad[0]
            raise InputError(self.path, msg, line=bad_line, field=fname) from err
        drop = {b[0] for b in bad}
        block.bad.update(b[1] for b in bad)
        parts = raw.split(b"\n")
        block.lines = [line + i for i in range(len(parts)) if line + i not in drop]
        block.raw = b"\n".join(parts[n - line] for n in block.lines)


def time_order_mask(
    block: Block,
    t: np.ndarray,
    last_t: float | None,
    on_bad: str,
    field_name: str,
    hint: str = "--on-bad skip drops such rows",
) -> tuple[np.ndarray | None, float | None]:
    """Check that ``t`` never goes back (also across blocks); returns (keep mask or None, last t).

    With ``on_bad="skip"`` rows earlier than the latest time seen are dropped (mask); otherwise
    the first such row raises :class:`InputError` naming its line (and ``hint``, the way out).
    """
    if not len(t):
        return None, last_t
    prev = np.maximum.accumulate(np.r_[-np.inf if last_t is None else last_t, t[:-1]])
    back = t < prev
    new_last = float(max(prev[-1], t[-1]))
    if not back.any():
        return None, new_last
    if on_bad == "error":
        row = int(np.argmax(back))
        raise InputError(
            block.path,
            f"time goes back ({float(t[row])!r} after {float(prev[row])!r}); "
            f"rows must be in time order ({hint})",
            line=block.line_of_row(row),
            field=field_name,
        )
    return ~back, new_last
