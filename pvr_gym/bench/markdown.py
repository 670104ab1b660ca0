"""Text that goes into a Markdown table: one escaping rule for the board and the reports (a leaf)."""

from __future__ import annotations

from typing import Any


def md_cell(text: Any) -> str:
    """A value as one Markdown table cell: no line break, no pipe, no raw HTML.

    >>> md_cell("evil\\n| 1 | <b>x</b>")
    'evil &#124; 1 &#124; &lt;b&gt;x&lt;/b&gt;'
    """
    import html

    return html.escape(" ".join(str(text).split())).replace("|", "&#124;")
