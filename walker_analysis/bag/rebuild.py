"""What ``walker bag recover`` keeps of a damaged MCAP file: one implementation for recover, which
writes it, and for ``walker bag info``'s ``Recoverable:`` count, which counts it.

:func:`salvage_file` reads the file and hands each message it keeps to a sink: recover's
BagWriter, or a :class:`Counter` for info (so the count info prints is what recover writes). With
an intact summary, every chunk its chunk index lists that decodes is kept; without one
(:mod:`salvage`), the file is read record by record, resynchronising after damage.

A message's channel comes from, in order: its channel record; the summary section, when still
readable; metadata.yaml's topic at that position, for a file whose channel ids follow
metadata.yaml's topic order: BagWriter (the recorder, every ``walker`` tool) registers the
channels 1, 2, ... in that order in every file of a bag, so this holds when the header names
this library (or is lost) and no surviving channel record contradicts it (checked by a second
scan, only then). A channel whose schema record was lost takes its type from the summary or from
metadata.yaml's entry of its topic. A type known only from metadata.yaml gets its surviving
schema record's text, or the text BagWriter gives the recorder's topics (the installed .msg files
with their dependencies), or none when the type is not installed (as the recorder records it).
Messages of channels no source names are counted per channel id and reported, never dropped
silently.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from mcap.reader import SeekingReader
from mcap.records import Channel, Header, Message, Schema

from walker_analysis.bag.chunks import ChunkMessage
from walker_analysis.bag.errors import BagChunkError, BagError, BagFormatError, MessageDefinitionError
from walker_analysis.bag.layout import BagLayout
from walker_analysis.bag.mcapfile import MESSAGE_ENCODING, READ_ERRORS, McapFile
from walker_analysis.bag.metadata import BagMetadata, TopicMetadata
from walker_analysis.bag.qos import QosProfile, parse_qos_profiles
from walker_analysis.bag.salvage import Gap, IndexCount, Salvaged, ScanState, SkippedRecord, scan
from walker_analysis.bag.verify import bad_chunk, check_file
from walker_analysis.bag.writer import LIBRARY


class Sink(Protocol):
    """Where the kept messages go: the parts of BagWriter recovery uses."""

    def add_topic(
        self,
        name: str,
        type: str,
        qos_profiles: str | Sequence[QosProfile] = "",
        *,
        type_description_hash: str | None = None,
        message_definition: str | None = None,
        schema_encoding: str | None = None,
    ) -> int: ...

    def write(
        self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None: ...


class Counter:
    """A sink that keeps nothing: the messages are counted in the FileRecovery (``walker bag info``)."""

    def add_topic(self, *_args: Any, **_options: Any) -> int:
        return 0

    def write(self, *_args: Any) -> None:
        return None


@dataclass
class SkippedChunk:
    """A chunk that could not be kept: where, why, what it held."""

    path: str
    offset: int
    reason: str
    start_ns: int
    end_ns: int
    messages: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "offset": self.offset,
            "reason": self.reason,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "messages": dict(self.messages),
        }


@dataclass
class UnresolvedChannel:
    """Messages skipped because no source names their channel (or its type): how many, and why."""

    channel_id: int
    reason: str
    messages: int = 0


@dataclass
class FileRecovery:
    """What was salvaged from one MCAP file (``bytes_kept``: up to the end of the last complete
    record). ``damaged`` is the file read: the ``.damaged`` original, or the source with --out."""

    output: Path
    damaged: Path
    problem: str
    messages_recovered: int = 0
    chunks_recovered: int = 0
    bytes_total: int = 0
    bytes_kept: int = 0
    stop_reason: str = ""
    topics: dict[str, int] = field(default_factory=dict)
    skipped: list[SkippedChunk] = field(default_factory=list)
    gaps: list[Gap] = field(default_factory=list)
    unresolved: dict[int, UnresolvedChannel] = field(default_factory=dict)

    @property
    def bytes_dropped(self) -> int:
        return self.bytes_total - self.bytes_kept

    @property
    def messages_without_channel(self) -> int:
        return sum(u.messages for u in self.unresolved.values())


def file_problem(path: Path, hint: str) -> str | None:
    """Why the MCAP file ``path`` needs recovering, or None when it is intact."""
    try:
        file = McapFile(path, hint, allow_scan=False)
    except BagFormatError as error:
        return error.why
    try:
        bad = check_file(file).bad_chunks
    finally:
        file.close()
    return f"{len(bad)} corrupt chunk(s)" if bad else None


def nothing_recovered(result: FileRecovery, shown: Path) -> str | None:
    """The error recover stops with when ``result`` kept no message of a damaged file, else None."""
    if result.messages_recovered or not (result.bytes_dropped > 0 or result.gaps):
        return None
    lost = result.messages_without_channel
    unnamed = f"; {lost} messages of channels no record names were skipped" if lost else ""
    return (
        f"{shown}: nothing recovered: no intact record with messages in its {result.bytes_total} "
        f"bytes ({result.stop_reason}{unnamed}); a recoverable file has MCAP chunks that pass their "
        "CRC check. The file is left as it was"
    )


def salvage_file(
    source: Path, output: Path, problem: str, hint: str, sink: Sink, metadata: BagMetadata | None
) -> FileRecovery:
    """Hand every message that can be kept from the damaged file ``source`` to ``sink``; what was
    kept and skipped (``output``: where the sink writes, for the report). ``metadata``: the bag's
    metadata.yaml, a source of channels (module docstring)."""
    size = source.stat().st_size
    result = FileRecovery(output=output, damaged=source, problem=problem, bytes_total=size)
    try:
        file = McapFile(source, hint, allow_scan=False)
    except BagFormatError:
        _from_scan(source, size, sink, result, metadata)
        return result
    try:
        if file.summary.chunk_indexes:
            _from_summary(file, sink, result)
        else:
            _from_scan(source, size, sink, result, metadata)
    finally:
        file.close()
    return result


def recoverable_messages(layout: BagLayout, hint: str = "") -> int | None:
    """The messages the bag has after ``walker bag recover`` (the intact files' and what
    recover keeps of the others); None when a file cannot be read."""
    total = 0
    try:
        for path in layout.files:
            problem = file_problem(path, hint)
            if problem is None:
                file = McapFile(path, hint, allow_scan=False)
                try:
                    total += int(file.statistics.message_count)
                finally:
                    file.close()
                continue
            result = salvage_file(path, path, problem, hint, Counter(), layout.metadata)
            if nothing_recovered(result, path) is not None:
                return 0  # recover stops there and changes nothing
            total += result.messages_recovered
    except BagFormatError:  # not an MCAP file at all: recover refuses it
        return 0
    except (BagError, OSError):
        return None
    return total


# --- the two ways through a file ----------------------------------------------------------------
def _from_summary(file: McapFile, sink: Sink, result: FileRecovery) -> None:
    """Keep every chunk the intact summary lists that decodes; skip and describe the others."""
    summary = (dict(file.summary.schemas), dict(file.summary.channels))
    channels = _Channels(file.path, file.size_bytes, sink, result, None, summary)
    for channel in sorted(file.summary.channels.values(), key=lambda c: c.id):
        channels.add_record(channel)
    for index in sorted(file.summary.chunk_indexes, key=lambda i: i.chunk_start_offset):
        try:
            messages = file.load_chunk(index)
        except BagChunkError as error:
            bad = bad_chunk(file, index, error.reason)
            result.skipped.append(
                SkippedChunk(bad.path, bad.offset, bad.reason, bad.start_ns, bad.end_ns, dict(bad.messages))
            )
            continue
        result.chunks_recovered += 1
        for message in messages:
            channels.write(message)
    result.bytes_kept = result.bytes_total
    result.stop_reason = "summary intact"


def _from_scan(path: Path, size: int, sink: Sink, result: FileRecovery, metadata: BagMetadata | None) -> None:
    """Keep every complete, decodable record of a file without usable summary."""
    state = ScanState()
    channels = _Channels(path, size, sink, result, metadata, _summary_definitions(path))
    last_skipped: SkippedChunk | None = None
    with open(path, "rb") as stream:
        for item in scan(stream, size, path, state):
            if isinstance(item, SkippedRecord):
                last_skipped = SkippedChunk(str(path), item.offset, item.reason, item.start_ns, item.end_ns)
                result.skipped.append(last_skipped)
                continue
            if isinstance(item, IndexCount):
                if last_skipped is not None:
                    topic = channels.name(item.channel_id)
                    last_skipped.messages[topic] = last_skipped.messages.get(topic, 0) + item.count
                continue
            last_skipped = None
            record = item.record
            if isinstance(record, Header):
                channels.library = record.library
            elif isinstance(record, Schema):
                channels.schemas[record.id] = record
            elif isinstance(record, Channel):
                channels.add_record(record)
            elif isinstance(record, Message):
                channels.write(record)
            # Metadata records (rosbag2's serialized metadata) are rewritten by the writer.
    result.gaps = list(state.gaps)
    # Past the data section's end only the summary follows, which the writer rebuilds.
    end = size if state.stop_reason == "end of data section" else state.offset
    result.bytes_kept = end - state.skipped_bytes
    result.chunks_recovered = state.chunks
    result.stop_reason = state.stop_reason


# --- channels -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Topic:
    """A topic to register with the sink (``definition`` None: built as BagWriter builds it)."""

    name: str
    type: str
    qos: str | tuple[QosProfile, ...]
    type_hash: str
    definition: str | None = None
    encoding: str | None = None


def _schema_text(schema: Schema) -> str:
    return bytes(schema.data).decode("utf-8", errors="replace")


_Definitions = tuple[dict[int, Schema], dict[int, Channel]]


def _summary_definitions(path: Path) -> _Definitions | None:
    """The schemas and channels of the file's summary section, or None when it is unreadable."""
    try:
        with open(path, "rb") as stream:
            summary = SeekingReader(stream).get_summary()
    except READ_ERRORS:
        return None
    if summary is None:
        return None
    return dict(summary.schemas), dict(summary.channels)


def _ordinal(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


class _Channels:
    """The damaged file's channels, by id: resolved from the sources in the module docstring,
    registered with the sink once, and the messages of unresolved ones counted."""

    def __init__(
        self,
        path: Path,
        size: int,
        sink: Sink,
        result: FileRecovery,
        metadata: BagMetadata | None,
        summary: _Definitions | None,
    ) -> None:
        self.path, self.size, self.sink, self.result, self.metadata = path, size, sink, result, metadata
        self.schemas: dict[int, Schema] = {}
        self.library: str | None = None  # the header's, when it was read
        self._records: dict[int, Channel] = {}
        self._summary = summary  # the summary section's schemas and channels, when readable
        self._topics: dict[int, str] = {}  # channel id -> topic registered with the sink
        self._types: dict[str, str] = {}  # topic -> type registered
        self._order: str | None = None  # why metadata.yaml's order is not the channel ids ('' = it is)

    # -- messages ---------------------------------------------------------------------------------
    def write(self, message: Message | ChunkMessage) -> None:
        topic = self._topics.get(message.channel_id)
        if topic is None and message.channel_id not in self.result.unresolved:
            topic = self._resolve(message.channel_id)
        if topic is None:
            self.result.unresolved[message.channel_id].messages += 1
            return
        self.sink.write(topic, message.data, message.log_time, message.publish_time)
        self.result.messages_recovered += 1
        self.result.topics[topic] = self.result.topics.get(topic, 0) + 1

    def name(self, channel_id: int) -> str:
        """The topic of ``channel_id`` for a report (``#<id>`` when no source names it)."""
        known = self._topics.get(channel_id)
        if known is not None:
            return known
        record = self._records.get(channel_id) or self._spare_channel(channel_id)
        if record is not None:
            return record.topic
        listed = self._listed_at(channel_id)
        return listed.name if isinstance(listed, TopicMetadata) else f"#{channel_id}"

    # -- channel records ----------------------------------------------------------------------------
    def add_record(self, channel: Channel) -> None:
        """A channel record: registered at once (so a topic without messages is kept too)."""
        self._records[channel.id] = channel
        topic = self._from_record(channel)
        if isinstance(topic, str):
            self._unresolved(channel.id, topic)
        else:
            self._register(channel.id, topic)

    def _from_record(self, channel: Channel) -> _Topic | str:
        qos = channel.metadata.get("offered_qos_profiles", "")
        try:
            parse_qos_profiles(qos)
        except BagFormatError:
            qos = ""
        type_hash = channel.metadata.get("topic_type_hash", "")
        spare = self._summary[0] if self._summary is not None else {}
        schema = self.schemas.get(channel.schema_id) or spare.get(channel.schema_id)
        if schema is not None:
            return _Topic(channel.topic, schema.name, qos, type_hash, _schema_text(schema), schema.encoding)
        listed = self._listed_named(channel.topic)
        if isinstance(listed, TopicMetadata):  # its schema record was lost: metadata.yaml has the type
            return self._from_metadata(listed, qos or listed.offered_qos_profiles, type_hash)
        return (
            f"{channel.topic}: its schema record (id {channel.schema_id}) was "
            f"lost; {self._no_summary('schema')}; {listed}"
        )

    # -- channels without record ------------------------------------------------------------------
    def _resolve(self, channel_id: int) -> str | None:
        """The topic of a channel met in a message before (or without) its record, registered."""
        spare = self._spare_channel(channel_id)
        if spare is not None:  # the summary section repeats its record
            self.add_record(spare)
            return self._topics.get(channel_id)
        listed = self._listed_at(channel_id)
        if isinstance(listed, str):
            self._unresolved(
                channel_id,
                f"no channel record survived; {self._no_summary('channel')}; {listed}",
            )
            return None
        if not self._register(channel_id, self._from_metadata(listed, listed.offered_qos_profiles, None)):
            return None
        return self._topics[channel_id]

    def _spare_channel(self, channel_id: int) -> Channel | None:
        return self._summary[1].get(channel_id) if self._summary is not None else None

    def _no_summary(self, what: str) -> str:
        return "no summary section" if self._summary is None else f"the summary section has no such {what}"

    def _from_metadata(
        self, listed: TopicMetadata, qos: str | Sequence[QosProfile], type_hash: str | None
    ) -> _Topic:
        """A topic whose type metadata.yaml gives: a surviving schema of that type, or none."""
        spare = self._summary[0].values() if self._summary is not None else ()
        schema = next((s for s in (*self.schemas.values(), *spare) if s.name == listed.type), None)
        profiles = qos if isinstance(qos, str) else tuple(qos)
        hashed = type_hash or listed.type_description_hash
        if schema is None:
            return _Topic(listed.name, listed.type, profiles, hashed)
        return _Topic(listed.name, listed.type, profiles, hashed, _schema_text(schema), schema.encoding)

    # -- metadata.yaml ------------------------------------------------------------------------------
    def _listed_named(self, topic: str) -> TopicMetadata | str:
        """metadata.yaml's entry of ``topic``, or why there is none."""
        if self.metadata is None:
            return "no usable metadata.yaml"
        info = self.metadata.topic(topic)
        if info is None:
            return f"metadata.yaml does not list {topic}"
        return self._usable(info.topic_metadata)

    def _listed_at(self, channel_id: int) -> TopicMetadata | str:
        """metadata.yaml's topic at ``channel_id``'s position, or why it is not that channel's."""
        if self.metadata is None:
            return "no usable metadata.yaml"
        topics = self.metadata.topics_with_message_count
        if not 1 <= channel_id <= len(topics):
            return f"metadata.yaml lists {len(topics)} topic(s), not a {_ordinal(channel_id)}"
        order = self._order_problem()
        if order:
            return f"metadata.yaml's topic order is not this file's channel order ({order})"
        return self._usable(topics[channel_id - 1].topic_metadata)

    @staticmethod
    def _usable(listed: TopicMetadata) -> TopicMetadata | str:
        if listed.serialization_format not in (MESSAGE_ENCODING, "") or not listed.type:
            return (
                f"metadata.yaml gives {listed.name} type {listed.type!r} in "
                f"{listed.serialization_format!r}, not a cdr message type"
            )
        return listed

    def _order_problem(self) -> str:
        """'' when this file's channel ids are metadata.yaml's topic positions, else why not."""
        if self._order is not None:
            return self._order
        if self.library is not None and self.library != LIBRARY:
            self._order = f"the file was written by {self.library!r}, not {LIBRARY!r}"
            return self._order
        assert self.metadata is not None
        topics = self.metadata.topics_with_message_count
        known = dict(self._summary[1]) if self._summary is not None else {}
        known.update(_channel_records(self.path, self.size))
        self._order = ""
        for channel in sorted(known.values(), key=lambda c: c.id):
            if 1 <= channel.id <= len(topics) and topics[channel.id - 1].topic_metadata.name != channel.topic:
                listed = topics[channel.id - 1].topic_metadata.name
                self._order = (
                    f"channel {channel.id} is {channel.topic}, metadata.yaml's {_ordinal(channel.id)} "
                    f"topic {listed}"
                )
                break
        return self._order

    # -- the sink -------------------------------------------------------------------------------------
    def _unresolved(self, channel_id: int, reason: str) -> None:
        self.result.unresolved.setdefault(channel_id, UnresolvedChannel(channel_id, reason))

    def _register(self, channel_id: int, topic: _Topic) -> bool:
        known = self._types.get(topic.name)
        if known is not None and known != topic.type:
            self._unresolved(
                channel_id,
                f"{topic.name} of type {topic.type}: the topic is recovered with type {known} already",
            )
            return False
        if known is None:
            options: dict[str, Any] = {
                "type_description_hash": topic.type_hash,
                "message_definition": topic.definition,
                "schema_encoding": topic.encoding,
            }
            qos = topic.qos if isinstance(topic.qos, str) else list(topic.qos)
            try:
                self.sink.add_topic(topic.name, topic.type, qos, **options)
            except MessageDefinitionError:  # not installed: kept without definition, as the recorder does
                self.sink.add_topic(topic.name, topic.type, qos, **{**options, "message_definition": ""})
            self._types[topic.name] = topic.type
        self._topics[channel_id] = topic.name
        return True


def _channel_records(path: Path, size: int) -> dict[int, Channel]:
    """Every channel record a scan of the file finds (to check metadata.yaml's order against)."""
    found: dict[int, Channel] = {}
    with open(path, "rb") as stream:
        for item in scan(stream, size, path, ScanState()):
            if isinstance(item, Salvaged) and isinstance(item.record, Channel):
                found.setdefault(item.record.id, item.record)
    return found
