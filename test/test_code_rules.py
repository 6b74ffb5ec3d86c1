"""Rules every module of lirl_ros/ keeps, checked on the source (ast and tokenize, like
test_layers.py, so every module is read, imported or not).

- No function or method longer than MAX_FUNCTION_LINES: a longer one does several things,
  and each deserves a name.
- No issue references in comments or docstrings: the code says what it does and why; which
  issue asked for it is the history's business (git log, docs/journal).
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from collections.abc import Iterator
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "lirl_ros"
#: Longest function or method, def line to last line (docstring and comments included).
MAX_FUNCTION_LINES = 100
#: "issue 16", "Issue #16", "issues 13 and 14", "PR 12", "pull request #12", "GH-12"; a bare "#16"
#: (a '#' right before digits, not after a word character: not "drive{id}#{seq}" or "C#4").
ISSUE_REFERENCE = re.compile(
    r"\b(?:issues?|PR|pull\s+requests?)\s*#?\d+|\bGH-\d+|(?<![\w#&])#\d+\b", re.IGNORECASE)


def _sources() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def _name(path: Path) -> str:
    return str(path.relative_to(PACKAGE.parent))


def _functions(tree: ast.AST) -> Iterator[tuple[str, ast.FunctionDef | ast.AsyncFunctionDef]]:
    """(qualified name, node) of every function and method, nested ones included."""
    def walk(node: ast.AST, prefix: str) -> Iterator[tuple[str, ast.AST]]:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield f"{prefix}{child.name}", child
                yield from walk(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                yield from walk(child, f"{prefix}{child.name}.")
            else:
                yield from walk(child, prefix)

    yield from walk(tree, "")


def _prose(source: str) -> Iterator[tuple[int, str]]:
    """(line, text) of every comment and docstring line:
    module, class and function docstrings and the bare strings documenting attributes."""
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            yield token.start[0], token.string
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            for statement in node.body:
                if (isinstance(statement, ast.Expr) and isinstance(statement.value, ast.Constant)
                        and isinstance(statement.value.value, str)):
                    for offset, line in enumerate(statement.value.value.splitlines()):
                        yield statement.lineno + offset, line


def test_no_function_is_longer_than_the_limit():
    too_long = []
    for path in _sources():
        for name, node in _functions(ast.parse(path.read_text(encoding="utf-8"))):
            lines = node.end_lineno - node.lineno + 1
            if lines > MAX_FUNCTION_LINES:
                too_long.append(f"{_name(path)}:{node.lineno} {name}: {lines} lines")
    assert not too_long, (f"longer than {MAX_FUNCTION_LINES} lines (split them):\n"
                          + "\n".join(too_long))


def test_no_issue_references_in_comments_or_docstrings():
    found = [f"{_name(path)}:{line}: {text.strip()}"
             for path in _sources()
             for line, text in _prose(path.read_text(encoding="utf-8"))
             if ISSUE_REFERENCE.search(text)]
    assert not found, "issue references (say what and why instead):\n" + "\n".join(found)


def test_the_issue_pattern_flags_references_and_nothing_else():
    for reference in ("issue 16", "(Issue #16)", "issues 13 and 14", "see #12", "PR 3",
                      "pull request #7", "GH-21", "#16: a fix"):
        assert ISSUE_REFERENCE.search(reference), reference
    for text in ("the issue is the order", "an issue's wording", "objective (6)",
                 "drive {id}#{seq}", "noqa: E402", "type: ignore[attr-defined]",
                 "## Input limits", "x10 per try", "tissue 4", "C#4", "&#39;"):
        assert not ISSUE_REFERENCE.search(text), text


def test_no_formatter_markers():
    """No formatter runs here (ruff check is the style gate), so a '# fmt: skip' or
    '# fmt: off' says nothing and is kept out of the package, its tests and benches."""
    root = PACKAGE.parent
    marked = [f"{path.relative_to(root)}:{line}" for folder in ("lirl_ros", "test", "bench")
              for path in sorted((root / folder).rglob("*.py"))
              for line, comment in _comments(path.read_text(encoding="utf-8"))
              if re.match(r"#\s*fmt:\s*(skip|off|on)\b", comment)]
    assert not marked, f"formatter markers: {marked}"


def _comments(source: str) -> Iterator[tuple[int, str]]:
    """(line, text) of every comment token."""
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            yield token.start[0], token.string
