"""Sphinx directives that generate reference pages from the code itself.

``.. rectipose-cli::``
    The command-line reference: the ``--help`` text of ``rectipose`` and of every
    subcommand, as ``rectipose.cli.build_parser()`` builds them, one section each
    (label ``cli-<command>``). Nothing is retyped, so the page cannot drift from
    the parser.
``.. rectipose-statuses::``
    A table of the per-posture statuses in :data:`rectipose.rectify.STATUSES`,
    each with the ``#:`` comment that documents it in ``rectipose/rectify/result.py``.
"""

from __future__ import annotations

import argparse
import os
import textwrap

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.pycode import ModuleAnalyzer
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective

logger = logging.getLogger(__name__)

HELP_WIDTH = 78  # fits the code blocks of the theme at a 1400-pixel window


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The sub-parsers of ``parser`` by name, in the order ``--help`` lists them."""
    found: dict[str, argparse.ArgumentParser] = {}
    for action in parser._actions:  # argparse keeps sub-parsers only here
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                found[choice.dest] = action.choices[choice.dest]
            for name, sub in action.choices.items():  # aliases without help
                found.setdefault(name, sub)
    return found


def _help(parser: argparse.ArgumentParser) -> str:
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(HELP_WIDTH)  # argparse wraps to $COLUMNS
    try:
        return parser.format_help()
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


class CliDirective(SphinxDirective):
    """Render ``--help`` of the ``rectipose`` command and of each subcommand."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        """Insert one section per command, each with its ``--help`` text."""
        from rectipose.cli import build_parser

        parser = build_parser()
        lines = [
            ".. _cli-rectipose:",
            "",
            "``rectipose``",
            "-------------",
            "",
            ".. code-block:: text",
            "",
            *textwrap.indent(_help(parser), "   ").splitlines(),
            "",
        ]
        for name, sub in subcommands(parser).items():
            title = f"``rectipose {name}``"
            lines += [
                f".. _cli-{name}:",
                "",
                title,
                "-" * len(title),
                "",
                ".. code-block:: text",
                "",
                *textwrap.indent(_help(sub), "   ").splitlines(),
                "",
            ]
        source = "rectipose.cli.build_parser()"
        self.state_machine.insert_input(StringList(lines, source=source), "rectipose.cli")
        return []


class StatusesDirective(SphinxDirective):
    """A table of ``rectipose.rectify.STATUSES`` with their documenting comments."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        """A list-table: status value, constant name, documenting comment."""
        from rectipose.rectify import result

        docs = ModuleAnalyzer.for_module(result.__name__).find_attr_docs()
        by_value = {}
        for (_, attr), comment in docs.items():
            value = getattr(result, attr, None)
            if isinstance(value, str):
                by_value[value] = (attr, " ".join(line.strip() for line in comment if line.strip()))
        lines = [
            ".. list-table::",
            "   :header-rows: 1",
            "   :widths: 25 20 55",
            "",
            "   * - ``status``",
            "     - constant",
            "     - meaning",
        ]
        for value in result.STATUSES:
            attr, text = by_value.get(value, ("", ""))
            if not text:
                logger.warning("status %r has no #: comment in %s", value, result.__name__)
            lines += [f"   * - ``{value!r}``".replace("'", '"'), f"     - ``{attr}``", f"     - {text}"]
        node = nodes.container()
        self.state.nested_parse(StringList(lines, source=result.__name__), self.content_offset, node)
        return node.children


def _report_intersphinx(app) -> None:
    skipped = getattr(app.config, "intersphinx_skipped", None) or []
    if skipped:
        logger.info(
            "intersphinx: no inventory reachable for %s; those names are left as plain text "
            "(see RECTIPOSE_DOCS_INTERSPHINX in docs/conf.py)",
            ", ".join(skipped),
        )


def setup(app):
    """Register the directives and the intersphinx note."""
    app.add_config_value("intersphinx_skipped", [], "env")
    app.add_directive("rectipose-cli", CliDirective)
    app.add_directive("rectipose-statuses", StatusesDirective)
    app.connect("builder-inited", _report_intersphinx)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
