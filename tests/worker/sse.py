"""A small server-sent events reader over httpx (what an EventSource does, minus reconnecting)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import httpx


@dataclass
class Event:
    id: str | None
    event: str
    data: Any
    received_at: float  # time.time() when its blank line arrived


def read_events(response: httpx.Response, comments: list[str] | None = None) -> Iterator[Event]:
    """The events of an open ``text/event-stream`` response, until the server ends it."""
    event_id: str | None = None
    name = "message"
    data: list[str] = []
    for line in response.iter_lines():
        if line == "":
            if data:
                yield Event(event_id, name, json.loads("\n".join(data)), time.time())
            name, data = "message", []
            continue
        if line.startswith(":"):
            if comments is not None:
                comments.append(line)
            continue
        key, _, value = line.partition(":")
        value = value[1:] if value.startswith(" ") else value
        if key == "id":
            event_id = value
        elif key == "event":
            name = value
        elif key == "data":
            data.append(value)
