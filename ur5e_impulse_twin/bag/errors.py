"""The bag area's error and warning types.

Every message names the bag path, the topic where one is involved, and what is
wrong; it is built before raising (``bag_error`` does it), as in rosbags.
"""

from __future__ import annotations

import os

from ur5e_impulse_twin.core.errors import TwinError


class BagError(TwinError):
    """A path is not a readable rosbag2 bag, or a topic in it cannot be read as asked.

    ``path`` and ``topic`` repeat what the message names, for callers that
    want to react programmatically (the CLI only prints ``str(error)``).
    """

    def __init__(self, message: str, *, path: str = "", topic: str | None = None) -> None:
        super().__init__(message)
        self.path = path
        self.topic = topic


class BagWarning(UserWarning):
    """A bag was read only in part (truncated file, counts below the metadata, skipped topics)."""


def bag_location(path: str | os.PathLike[str], topic: str | None = None) -> str:
    """Return ``bag '<path>'`` or ``bag '<path>', topic '<topic>'`` for the start of a message."""
    where = f"bag {os.fspath(path)!r}"
    return f"{where}, topic {topic!r}" if topic is not None else where


def bag_error(path: str | os.PathLike[str], what: str, *, topic: str | None = None) -> BagError:
    """Build a BagError whose message names the bag, the topic (if any) and ``what`` is wrong."""
    return BagError(f"{bag_location(path, topic)}: {what}", path=os.fspath(path), topic=topic)
