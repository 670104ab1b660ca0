"""The content-hash key of a JSON-able value: what the caches (features, ONNX graphs, demos) and the suite
hash are keyed by.

Example:
    >>> content_key({"b": 1, "a": 2}) == content_key({"a": 2, "b": 1})
    True
    >>> len(content_key({"a": 1}, length=24))
    24
"""

from __future__ import annotations

import hashlib
import json
from typing import Any


def content_key(value: Any, length: int | None = None) -> str:
    """The sha256 hex digest of ``value`` as JSON with sorted keys (Python's default separators, so the
    keys of caches written before this helper are unchanged), cut to ``length`` characters if given."""
    return hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()[:length]
