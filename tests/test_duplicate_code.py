"""No near-copies in the installed packages: no run of 6 lines stands twice, not even with other names.

A line is compared by its *shape*: its tokens with every name, number and string replaced by a
placeholder (keywords and operators kept), so ``a = f(x, 1)`` and ``b = g(y, 2)`` are alike.
Comments, docstrings, imports, bare declarations (``x: np.ndarray``) and "thin" lines (fewer than 4 tokens: a lone ``)``,
``return x``, ``else:``) are left out before runs are formed, so a run is 6 lines of
substance. Two runs that overlap in one file count once, and a run of one line shape six
times over (``x = lane[0]``, ``v = lane[1]``, ...) is a table of like items, not copied logic.

The one exception is code that is copied on purpose: the hand-unrolled RK4 steps of the
kernels, where a loop over stages or tangent vectors would cost the vectorised inner loop its
speed. Such a function says so in a comment containing ``UNROLLED RK4`` with the reason, and
a run inside two such functions is not reported. The test fails on any other near-copy:
the second copy should call the first.

DESIGN CHOICE: a check of our own rather than pylint's duplicate-code, which compares lines
letter for letter and only across files, so it reports neither a copy with renamed variables
nor one inside a single module (issue 14 asks for near-copies).
"""

from __future__ import annotations

import ast
import io
import keyword
import tokenize
from collections import defaultdict
from pathlib import Path

from conftest import REPO

PACKAGES = ("rayduff_kernels", "worker", "service", "rayduff")
RUN = 6
THIN = 4
MARKER = "UNROLLED RK4"
# f-strings are one STRING token before Python 3.12, three kinds of token from 3.12 on
_FSTRING_START = getattr(tokenize, "FSTRING_START", -1)
_FSTRING_REST = (getattr(tokenize, "FSTRING_MIDDLE", -2), getattr(tokenize, "FSTRING_END", -3))


def _unrolled_ranges(source: str) -> list[tuple[int, int]]:
    """Line ranges of the functions whose body carries the marker comment."""
    lines = source.splitlines()
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            body = "\n".join(lines[node.lineno - 1:node.end_lineno])
            if MARKER in body:
                out.append((node.lineno, node.end_lineno))
    return out


def _shapes(path: Path) -> list[tuple[int, str]]:
    """(first line number, shape) of every substantial logical line of ``path``."""
    source = path.read_text()
    out: list[tuple[int, str]] = []
    tokens: list[str] = []
    start = None
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type in (tokenize.COMMENT, tokenize.NL, tokenize.INDENT, tokenize.DEDENT, tokenize.ENCODING):
            continue
        if tok.type in (tokenize.NEWLINE, tokenize.ENDMARKER):
            if tokens:
                first = tokens[0]
                docstring = len(tokens) == 1 and first == "S"
                importing = first in ("import", "from")
                # ``name: type`` alone: a declaration (a dataclass field), not logic
                declaring = len(tokens) > 2 and tokens[:2] == ["N", ":"] and "=" not in tokens
                if not docstring and not importing and not declaring and len(tokens) >= THIN:
                    out.append((start, " ".join(tokens)))
            tokens, start = [], None
            continue
        if start is None:
            start = tok.start[0]
        if tok.type == tokenize.NAME:
            tokens.append(tok.string if keyword.iskeyword(tok.string) else "N")
        elif tok.type == tokenize.NUMBER:
            tokens.append("0")
        elif tok.type in (tokenize.STRING, _FSTRING_START):
            tokens.append("S")
        elif tok.type in _FSTRING_REST:
            continue
        else:
            tokens.append(tok.string)
    return out


def near_copies(root: Path = REPO) -> list[str]:
    """Every pair of places that share a run of :data:`RUN` same-shape lines, as text."""
    windows: dict[tuple[str, ...], list[tuple[str, int, int]]] = defaultdict(list)
    exempt: dict[str, list[tuple[int, int]]] = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            rel = str(path.relative_to(root))
            exempt[rel] = _unrolled_ranges(path.read_text())
            lines = _shapes(path)
            for i in range(len(lines) - RUN + 1):
                key = tuple(shape for _, shape in lines[i:i + RUN])
                if len(set(key)) == 1:
                    continue  # a table of like lines
                windows[key].append((rel, lines[i][0], lines[i + RUN - 1][0]))

    def is_exempt(place) -> bool:
        rel, lo, hi = place
        return any(a <= lo and hi <= b for a, b in exempt[rel])

    found: dict[tuple, tuple] = {}
    for places in windows.values():
        if len(places) < 2:
            continue
        for a in range(len(places)):
            for b in range(a + 1, len(places)):
                p, q = places[a], places[b]
                if p[0] == q[0] and not (p[2] < q[1] or q[2] < p[1]):
                    continue  # overlapping runs of one file: a repetition inside one run
                if is_exempt(p) and is_exempt(q):
                    continue
                pair = (p[0], q[0])
                # keep the first run of each pair of regions (adjacent windows are one copy)
                key = (pair, p[1] // 20, q[1] // 20)
                found.setdefault(key, (p, q))
    return sorted(f"{p[0]}:{p[1]}-{p[2]} ~ {q[0]}:{q[1]}-{q[2]}" for p, q in found.values())


def test_the_check_finds_a_near_copy(tmp_path):
    # the check itself: a renamed copy inside one module is found, a marked unrolled one is not
    body = "\n".join(f"    v{i} = compute(a{i}, b{i} + {i}, c=[{i}, 2])" for i in range(RUN))
    pkg = tmp_path / "rayduff_kernels"
    pkg.mkdir()
    (pkg / "m.py").write_text(f"def f():\n{body}\n\n\ndef g():\n{body.replace('compute', 'other')}\n")
    assert len(near_copies(tmp_path)) == 1
    marked = f"def f():\n    # {MARKER}: speed\n{body}\n\n\ndef g():\n    # {MARKER}: speed\n{body}\n"
    (pkg / "m.py").write_text(marked)
    assert near_copies(tmp_path) == []


def test_no_near_copies_in_the_installed_packages():
    copies = near_copies()
    assert not copies, "near-copies (call one from the other, or mark a hand-unrolled RK4 loop):\n" + "\n".join(copies)
