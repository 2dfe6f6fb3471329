"""Tolerant sequential reading of fp-flight MCAP logs (complete, truncated or damaged).

    reader = LogReader("logs/run.mcap")          # BadInput if it is not an MCAP file
    for m in reader.messages({"/uav0/scan"}):    # LogMessage(topic, schema, log_time_ns, data)
        points, channels = unpack_points(m.json())
    reader.truncated, reader.problem             # True + why, if the file ended early

The file is read record by record without seeking, so a log cut short (a SIGKILLed run,
a copy cut mid-way) yields every message of every complete chunk and then stops; the
footer's absence marks it truncated. A chunk whose CRC or compression is damaged is
skipped whole and counted (``damaged_chunks``), and reading goes on with the next one.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from fp_flight.errors import BadInput

MCAP_MAGIC = b"\x89MCAP0\r\n"
_UNKNOWN = ("", "")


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
    (topic -> schema name), ``truncated``, ``damaged_chunks`` and ``problem`` fill in as
    messages are read; they are complete once :meth:`messages` is exhausted."""

    def __init__(self, path: str | Path) -> None:
        self.path = check_mcap(path)
        self.metadata: dict[str, dict[str, str]] = {}
        self.channels: dict[str, str] = {}
        self.truncated = False
        self.problem = ""
        self.complete = False
        self.damaged_chunks = 0
        self.orphan_messages = 0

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
            records = StreamReader(f, emit_chunks=True, record_size_limit=2**31).records
            while True:
                try:
                    rec = next(records)
                except StopIteration:
                    break
                except Exception as err:  # noqa: BLE001 - damage in the record framing:
                    self.truncated = True  # nothing after it can be found, stop here
                    self.problem = _describe(err)
                    break
                if isinstance(rec, Chunk):
                    try:
                        inner = breakup_chunk(rec, validate_crc=True)
                    except Exception:  # noqa: BLE001 - a damaged chunk is skipped whole
                        self.damaged_chunks += 1
                        continue
                else:
                    inner = [rec]
                for r in inner:
                    if isinstance(r, Message):
                        ch = chans.get(r.channel_id, _UNKNOWN)
                        if ch is _UNKNOWN:
                            self.orphan_messages += 1   # its channel was in a damaged chunk
                        elif ch is not None:
                            yield LogMessage(ch[0], ch[1], r.log_time, r.data)
                    elif isinstance(r, Channel):
                        schema = schemas.get(r.schema_id, "")
                        self.channels[r.topic] = schema
                        chans[r.id] = (r.topic, schema) if want(r.topic) else None
                    elif isinstance(r, Schema):
                        schemas[r.id] = r.name
                    elif isinstance(r, Metadata):
                        self.metadata[r.name] = dict(r.metadata)
                    elif isinstance(r, Footer):
                        self.complete = True
        if not self.complete:
            self.truncated = True
            self.problem = self.problem or "file ends before the MCAP footer"
        if self.damaged_chunks:
            note = f"{self.damaged_chunks} damaged chunk(s) skipped"
            if self.orphan_messages:
                note += f", {self.orphan_messages} later messages lost their channel"
            self.problem = f"{self.problem}; {note}" if self.problem else note


def _describe(err: Exception) -> str:
    name = type(err).__name__
    if name == "EndOfFile":
        return "file ends mid-record (truncated)"
    text = str(err).splitlines()[0] if str(err) else ""
    return f"damaged record: {name}{': ' + text if text else ''}"
