"""
MCAP files that survive the crash of their writer.

:class:`McapFile` writes an MCAP file whose chunks are closed and put on disk at least once
per ``sync_period`` seconds: a writer killed mid-recording leaves every complete chunk up to
its last period, and a file without the summary and footer that finishing would write.
:func:`recover` reads such a file sequentially up to its last complete record and writes a
finished copy (summary, chunk and message indexes, footer), which every MCAP reader opens.
It checks every chunk against its ``uncompressed_crc`` and copies intact chunks only: a
corrupt one is reported with the messages its message indexes say it held.
"""

from collections import Counter
from dataclasses import dataclass, field
import os
from pathlib import Path
import struct
import time

from mcap.exceptions import EndOfFile, InvalidMagic, McapError, RecordLengthLimitExceeded
from mcap.records import Channel, Chunk, Footer, Header, Message, MessageIndex, Schema
from mcap.stream_reader import breakup_chunk, CRCValidationError, StreamReader
from mcap.writer import CompressionType, MCAP0_MAGIC, Writer
import zstandard

COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}

# Longest wall-clock time (s) between two chunks reaching the disk: what a crash may lose.
SYNC_PERIOD = 1.0


class RecoverError(ValueError):
    """An input :func:`recover` cannot repair, or an output it must not write."""


def check_compression(compression):
    """Raise ValueError unless ``compression`` is a key of :data:`COMPRESSIONS`."""
    if compression not in COMPRESSIONS:
        raise ValueError(f'compression must be one of {sorted(COMPRESSIONS)}, '
                         f'got {compression!r}')


def _open_output(path):
    """Open ``path`` for writing; its directory must exist (it is never created)."""
    if not path.parent.is_dir():
        raise FileNotFoundError(f'the directory of {path} does not exist: create it, or '
                                'choose an output path in an existing directory')
    return open(path, 'wb')


class McapFile:
    """
    An MCAP file being written, whose complete chunks reach the disk every ``sync_period`` s.

    The chunk in progress is closed (compressed and written with its message indexes) and
    the file is fsync'd by :meth:`sync`; :meth:`add_message` calls it once ``sync_period``
    seconds have passed since the last one, and a writer that may go a period without a
    message calls :meth:`sync_if_due` after waiting :meth:`seconds_to_sync`. Compression works
    per chunk, so a shorter period compresses less. ``now``: the monotonic clock in seconds
    the period is measured with (injectable for tests). :meth:`finish` writes the summary
    and footer; a file never finished is what :func:`recover` repairs.
    """

    def __init__(self, path, compression='zstd', profile='ros2', library='lqrfl_ros',
                 sync_period=SYNC_PERIOD, now=time.monotonic):
        check_compression(compression)
        if not sync_period > 0.0:
            raise ValueError(f'sync_period must be > 0 s, got {sync_period!r}')
        self.path = Path(path)
        self._now = now
        self._period = sync_period
        self._file = _open_output(self.path)
        try:
            self._writer = Writer(self._file, compression=COMPRESSIONS[compression])
            self._writer.start(profile=profile, library=library)
            self.sync()
        except BaseException:
            self._file.close()
            raise

    def register_schema(self, name, encoding, data):
        """Register a schema; return its id."""
        return self._writer.register_schema(name, encoding, data)

    def register_channel(self, topic, message_encoding, schema_id, metadata=None):
        """Register a channel of ``schema_id`` (0: none); return its id."""
        return self._writer.register_channel(topic, message_encoding, schema_id,
                                             metadata or {})

    def add_message(self, channel_id, log_time, data, publish_time, sequence=0):
        """Add a message to the chunk in progress, then sync if a period has passed."""
        self._writer.add_message(channel_id, log_time, data, publish_time, sequence=sequence)
        self.sync_if_due()

    def seconds_to_sync(self):
        """Return how long until the next sync is due (0 when it is)."""
        return max(self._next_sync - self._now(), 0.0)

    def sync_if_due(self):
        """Sync if ``sync_period`` has passed since the last sync."""
        if self._now() >= self._next_sync:
            self.sync()

    def sync(self):
        """Close the chunk in progress and put every byte written so far on the disk."""
        # The period runs from the closing of the chunk: a slow fsync does not lengthen it.
        self._next_sync = self._now() + self._period
        self._writer.flush()
        os.fsync(self._file.fileno())

    def finish(self):
        """Write the last chunk, the summary and the footer, sync and close the file."""
        try:
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()

    def close(self):
        """Close the file as it is, unfinished unless :meth:`finish` ran (idempotent)."""
        self._file.close()


@dataclass
class CorruptChunk:
    """A chunk :func:`recover` dropped: where it starts, why, and what it held per channel."""

    offset: int
    reason: str
    # Messages per channel id, from the message indexes that follow the chunk.
    messages: Counter = field(default_factory=Counter)


@dataclass
class Recovery:
    """What :func:`recover` copied and dropped: messages per topic, and how the input ended."""

    messages: dict = field(default_factory=dict)
    # The input had its footer: it was finished, and nothing was missing.
    finished: bool = False
    # Bytes after the input's last complete record, dropped (a record cut by the crash).
    dropped_bytes: int = 0
    corrupt_chunks: list = field(default_factory=list)
    # Messages not copied, per topic: those of corrupt chunks, and those on a channel whose
    # definition was in one (a channel defined nowhere else is named by its id).
    lost: Counter = field(default_factory=Counter)

    @property
    def truncated(self):
        """Return True when the input ended inside a record."""
        return self.dropped_bytes > 0

    @property
    def intact(self):
        """Return True when every chunk read was intact: nothing dropped but a cut record."""
        return not self.corrupt_chunks and not self.lost


def _records(stream, size):
    """
    Yield ``(record, end)`` for each complete record of an MCAP stream, ``end`` its offset.

    ``stream`` is past the magic. Stops without error where the data ends, whether or not
    a footer was reached: a record cut by the end of the file is not yielded. Chunks are
    yielded whole (see :func:`_chunk_records`).
    """
    # No record is longer than the file: a longer length is the bytes of a cut record.
    reader = StreamReader(stream, skip_magic=True, emit_chunks=True, record_size_limit=size)
    try:
        for record in reader.records:
            yield record, stream.tell()
    except (EndOfFile, InvalidMagic, RecordLengthLimitExceeded, struct.error):
        return


def _chunk_records(chunk):
    """
    Return the records of ``chunk``, checked against its ``uncompressed_crc``.

    :raises ValueError: saying why the chunk is corrupt (a CRC that does not match, data
        that does not decompress, or records that do not parse).
    """
    try:
        return breakup_chunk(chunk, validate_crc=True)
    except CRCValidationError as exc:
        raise ValueError(f'CRC {exc.actual:#010x} where the chunk says '
                         f'{exc.expected:#010x}') from exc
    except (zstandard.ZstdError, McapError, struct.error, ValueError, RuntimeError) as exc:
        # lz4 raises RuntimeError for data that does not decompress.
        raise ValueError(f'it does not decompress and parse ({exc})') from exc


class _Copy:
    """Schemas, channels and messages copied into ``output``, with new ids."""

    def __init__(self, output, path, recovery):
        self.output, self.path, self.recovery = output, path, recovery
        self.schemas, self.channels, self.topics = {0: 0}, {}, {}

    def _new_id(self, ids, old_id, what):
        if old_id not in ids:
            raise RecoverError(f'{self.path}: a record refers to {what} {old_id} before the '
                               'file defines it, so it is not an MCAP file recover can read')
        return ids[old_id]

    def record(self, record):
        """Copy one schema, channel or message; a footer marks the input finished."""
        recovery = self.recovery
        if isinstance(record, Schema) and record.id not in self.schemas:
            self.schemas[record.id] = self.output.register_schema(
                record.name, record.encoding, record.data)
        elif isinstance(record, Channel) and record.id not in self.channels:
            if record.schema_id not in self.schemas and recovery.corrupt_chunks:
                return  # its schema was in a corrupt chunk: its messages are lost
            self.channels[record.id] = self.output.register_channel(
                record.topic, record.message_encoding,
                self._new_id(self.schemas, record.schema_id, 'schema'), record.metadata)
            self.topics[record.id] = record.topic
            recovery.messages.setdefault(record.topic, 0)
        elif isinstance(record, Message):
            if record.channel_id not in self.channels and recovery.corrupt_chunks:
                recovery.lost[self.topic(record.channel_id)] += 1
                return
            self.output.add_message(self._new_id(self.channels, record.channel_id, 'channel'),
                                    record.log_time, record.data, record.publish_time,
                                    record.sequence)
            recovery.messages[self.topics[record.channel_id]] += 1
        elif isinstance(record, Footer):
            recovery.finished = True

    def topic(self, channel_id):
        """Return the topic of ``channel_id``, or its id where no intact record defines it."""
        return self.topics.get(channel_id, f'channel {channel_id}')


def _copy(records, output, path, recovery, end):
    """
    Copy the intact records into ``output``, noting corrupt chunks; return the last end.

    ``end`` is where the records start. The message indexes that follow a corrupt chunk
    count its messages per channel; those of intact chunks are rebuilt by the writer.
    """
    copy, corrupt = _Copy(output, path, recovery), None
    for record, record_end in records:
        start, end = end, record_end
        if isinstance(record, MessageIndex):
            if corrupt is not None:
                corrupt.messages[record.channel_id] += len(record.records)
            continue
        corrupt = None
        inner = [record]
        if isinstance(record, Chunk):
            try:
                inner = _chunk_records(record)
            except ValueError as exc:
                corrupt = CorruptChunk(start, str(exc))
                recovery.corrupt_chunks.append(corrupt)
                continue
        for item in inner:
            copy.record(item)
    for chunk in recovery.corrupt_chunks:
        for channel_id, count in chunk.messages.items():
            recovery.lost[copy.topic(channel_id)] += count
    return end


def recover(in_path, out_path):
    """
    Write the schemas, channels and messages ``in_path`` holds into a finished ``out_path``.

    ``in_path`` is an MCAP file whose writer may have died: no summary or footer, and
    possibly a last record cut short. It is read sequentially up to its last complete
    record; ``out_path`` gets the same schemas, channels and messages (with their times and
    sequence numbers, in file order), in zstd chunks, with the summary, indexes and footer.
    A chunk whose data does not match its ``uncompressed_crc`` (or does not decompress) is
    not copied, in part or whole: it is listed in ``Recovery.corrupt_chunks``, and the
    messages it held, by its message indexes, in ``Recovery.lost``, with those on channels
    it alone defined. Records of other kinds (attachments, metadata) are not copied.
    ``out_path``'s directory must exist; ``out_path`` is overwritten, and must not be
    ``in_path``. Return a :class:`Recovery`.
    """
    in_path, out_path = Path(in_path), Path(out_path)
    with open(in_path, 'rb') as stream:
        if out_path.exists() and out_path.samefile(in_path):
            raise RecoverError(f'the output {out_path} is the input file: write the recovered '
                               'copy to another path')
        size = os.fstat(stream.fileno()).st_size
        magic = stream.read(len(MCAP0_MAGIC))
        if magic != MCAP0_MAGIC:
            raise RecoverError(f'{in_path} is not an MCAP file: '
                               + ('it is empty' if not magic else
                                  'it does not start with the MCAP magic bytes'))
        records = _records(stream, size)
        header, end = next(records, (None, None))
        if not isinstance(header, Header):
            raise RecoverError(f'{in_path} ends before its MCAP header: there is nothing to '
                               'recover')
        output = McapFile(out_path, profile=header.profile, library=header.library)
        recovery = Recovery()
        try:
            end = _copy(records, output, in_path, recovery, end)
            output.finish()
        except BaseException:
            output.close()
            out_path.unlink(missing_ok=True)
            raise
    recovery.dropped_bytes = 0 if recovery.finished else size - end
    return recovery
