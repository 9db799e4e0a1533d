"""Message times: a header's stamp in seconds, and the time of any message the stack carries."""

from __future__ import annotations

from google.protobuf.message import Message


def stamp_s(msg: Message) -> float:
    """`header.stamp` in seconds (every ragno.* message has a header; unset reads 0)."""
    return msg.header.stamp.ToNanoseconds() * 1e-9


def time_ns(msg: Message) -> int | None:
    """The stack time of a message: header.stamp, or `timestamp` (foxglove types); None."""
    fields = msg.DESCRIPTOR.fields_by_name
    if "header" in fields and msg.HasField("header") and msg.header.HasField("stamp"):
        return msg.header.stamp.ToNanoseconds()
    if "timestamp" in fields and msg.HasField("timestamp"):
        return msg.timestamp.ToNanoseconds()
    return None


def time_s(msg: Message) -> float | None:
    """`time_ns` in seconds."""
    ns = time_ns(msg)
    return None if ns is None else ns * 1e-9
