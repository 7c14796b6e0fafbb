"""A small XML tree with line numbers, from the standard library's expat parser.

:mod:`xml.etree.ElementTree` does not keep line numbers, which the error
messages for model files name; this keeps them and nothing else (no
namespaces, no external entities: expat does not fetch them, and it refuses
entity-expansion bombs).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat


@dataclass
class Element:
    """An XML element: its tag, attributes, children and the line it starts on."""

    tag: str
    attrib: dict[str, str]
    line: int
    children: list[Element] = field(default_factory=list)

    def findall(self, tag: str) -> list[Element]:
        """The direct children with this tag, in document order."""
        return [c for c in self.children if c.tag == tag]

    def find(self, tag: str) -> Element | None:
        """The first direct child with this tag, or ``None``."""
        return next((c for c in self.children if c.tag == tag), None)

    def get(self, key: str, default: str | None = None) -> str | None:
        """An attribute, or ``default``."""
        return self.attrib.get(key, default)


def parse(path: str | Path, what: str) -> Element:
    """The root element of an XML file.

    Raises
    ------
    ValueError
        Naming the file and the line of malformed XML (``what``: e.g. ``"URDF file"``).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"Expected an existing {what}, got {str(path)!r}")
    parser = expat.ParserCreate()
    stack: list[Element] = []
    roots: list[Element] = []

    def start(tag: str, attrib: dict[str, str]) -> None:
        el = Element(tag, dict(attrib), parser.CurrentLineNumber)
        (stack[-1].children if stack else roots).append(el)
        stack.append(el)

    def end(tag: str) -> None:
        stack.pop()

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        with path.open("rb") as fh:
            parser.ParseFile(fh)
    except expat.ExpatError as exc:
        reason = expat.ErrorString(exc.code)
        raise ValueError(
            f"Invalid XML in {what} {str(path)!r}, line {exc.lineno}, column {exc.offset + 1}: {reason}"
        ) from None
    if not roots:  # pragma: no cover - expat reports "no element found"
        raise ValueError(f"Invalid XML in {what} {str(path)!r}: no element")
    return roots[0]
