"""The reference page's parameter table, made from the controller's own tables.

An mkdocs hook (``hooks:`` in mkdocs.yml): where a page holds the marker
``<!-- parameters -->``, it is replaced by a table of every parameter of
``uuvctl.core.config.PARAMETERS`` (name, default, meaning) with its bounds
from ``BOUNDS``, so the site shows exactly what the node declares and checks.
The reference page must hold the marker, or the build fails.
"""

from __future__ import annotations

from uuvctl.core.config import BOUNDS, PARAMETERS, bound_text

MARKER = "<!-- parameters -->"
PAGE = "reference.md"


def _default(value) -> str:
    """A default as it is written in a parameter file."""
    if value is None:
        return "unset"
    if isinstance(value, bool):
        return "`true`" if value else "`false`"
    return f"`{value}`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def parameter_table() -> str:
    """Every parameter, one row each, in the order the node declares them."""
    rows = ["| parameter | default | bounds | meaning |", "|---|---|---|---|"]
    for name, (default, meaning) in PARAMETERS.items():
        bounds = bound_text(name) if name in BOUNDS else ""
        rows.append(f"| `{name}` | {_default(default)} | {bounds} | {_cell(meaning)} |")
    return "\n".join(rows)


def render(markdown: str) -> str:
    """The page with the marker replaced by the table."""
    return markdown.replace(MARKER, parameter_table())


def on_page_markdown(markdown, page, config, files):
    if page.file.src_uri == PAGE and MARKER not in markdown:
        from mkdocs.exceptions import PluginError

        raise PluginError(f"{PAGE} has lost its marker {MARKER}: the parameter table would be missing")
    return render(markdown)
