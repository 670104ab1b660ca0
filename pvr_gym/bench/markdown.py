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


def with_block(text: str, start: str, end: str, body: str) -> str:
    """``text`` with what lies between the markers ``start`` and ``end`` (both kept) replaced by ``body``; the
    caller checks that both markers are there.

    >>> with_block("a<!-- x -->old<!-- /x -->b", "<!-- x -->", "<!-- /x -->", "new")
    'a<!-- x -->new<!-- /x -->b'
    """
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    return head + start + body + end + tail
