"""Tolerant sequential reading of fp-flight MCAP logs (complete, truncated or damaged).

    reader = LogReader("logs/run.mcap")          # BadInput if it is not an MCAP file
    for m in reader.messages({"/uav0/scan"}):    # LogMessage(topic, schema, log_time_ns, data)
        points, channels = unpack_points(m.json())
    reader.truncated, reader.problem             # True + why, if the file ended early

The file is read record by record without seeking, so a log cut short (a SIGKILLed run,
a copy cut mid-way) yields every message of every complete chunk and then stops; the
footer's absence or the first damaged record marks it truncated.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from fp_flight.errors import BadInput

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True, slots=True)
class LogMessage:
    """One message: topic, schema name, log time (ns since mission start), raw JSON bytes."""

    topic: str
    schema: str
    log_time_ns: int
    data: bytes

    def json(self) -> Any:
        """The decoded JSON message."""
        return json.loads(self.data)


def check_mcap(path: str | Path) -> Path:
    """``path`` as a Path if it names a readable MCAP file, else ``BadInput`` (one line)."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except FileNotFoundError:
        raise BadInput(f"{p}: no such file") from None
    except IsADirectoryError:
        raise BadInput(f"{p}: is a directory, not an MCAP file") from None
    except OSError as err:
        raise BadInput(f"{p}: cannot read: {err.strerror or err}") from None
    if head != MCAP_MAGIC:
        raise BadInput(f"{p}: not an MCAP file (bad magic bytes)")
    return p


class LogReader:
    """Reads one log front to back. ``metadata`` (name -> key/values), ``channels``
    (topic -> schema name), ``truncated`` and ``problem`` fill in as messages are read;
    they are complete once :meth:`messages` is exhausted."""

    def __init__(self, path: str | Path) -> None:
        self.path = check_mcap(path)
        self.metadata: dict[str, dict[str, str]] = {}
        self.channels: dict[str, str] = {}
        self.truncated = False
        self.problem = ""
        self.complete = False

    def messages(self, topics: Collection[str] | Callable[[str], bool] | None = None
                 ) -> Iterator[LogMessage]:
        """Messages in file order whose topic is in ``topics`` (or passes it, if callable;
        all when None). Stops quietly at the end of the readable part of the file."""
        want: Callable[[str], bool]
        if topics is None:
            def want(_t: str) -> bool:
                return True
        elif callable(topics):
            want = topics
        else:
            wanted = frozenset(topics)
            want = wanted.__contains__
        schemas: dict[int, str] = {}
        chans: dict[int, tuple[str, str] | None] = {}
        with open(self.path, "rb") as f:
            records = StreamReader(f, validate_crcs=True, record_size_limit=2**31).records
            while True:
                try:
                    rec = next(records)
                except StopIteration:
                    break
                except Exception as err:  # noqa: BLE001 - any damage ends the readable part
                    self.truncated = True
                    self.problem = _describe(err)
                    return
                if isinstance(rec, Message):
                    ch = chans.get(rec.channel_id)
                    if ch is not None:
                        yield LogMessage(ch[0], ch[1], rec.log_time, rec.data)
                elif isinstance(rec, Channel):
                    schema = schemas.get(rec.schema_id, "")
                    self.channels[rec.topic] = schema
                    chans[rec.id] = (rec.topic, schema) if want(rec.topic) else None
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Metadata):
                    self.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    self.complete = True
        if not self.complete:
            self.truncated = True
            self.problem = self.problem or "file ends before the MCAP footer"


def _describe(err: Exception) -> str:
    name = type(err).__name__
    if name == "EndOfFile":
        return "file ends mid-record (truncated)"
    text = str(err).splitlines()[0] if str(err) else ""
    return f"damaged record: {name}{': ' + text if text else ''}"
