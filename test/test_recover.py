"""
Recordings that survive a crash: chunks on disk every second, and ``lqrfl recover``.

The end-to-end test kills a recording ``lqrfl run`` with SIGKILL and recovers the file; the
others write files with an injected clock, so no assertion depends on wall time.
"""

import math
import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import time

from lqrfl_ros.cli.main import main
from lqrfl_ros.tools import mcap_file
from lqrfl_ros.tools.mcap_file import McapFile, recover
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Chunk, Message, MessageIndex
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
import pytest

REPO = Path(__file__).resolve().parents[1]
# Start-up of a suite and its first seconds of recording on a loaded machine.
RECORDING_TIMEOUT = 180.0
# Seconds of receive times the crashed file must hold before the kill.
RECORDED_SPAN = 2.5


class FakeClock:
    """A monotonic clock the test moves by hand."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def stream_records(path):
    """Return ``[(record, end offset)]`` of a sequential read, up to where the data ends."""
    records = []
    with open(path, 'rb') as stream:
        try:
            for record in StreamReader(stream, emit_chunks=True).records:
                records.append((record, stream.tell()))
        except (EndOfFile, struct.error):
            pass
    return records


def stream_messages(path):
    """Return the messages a sequential read of ``path`` yields before the data ends."""
    messages = []
    with open(path, 'rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Message):
                    messages.append(record)
        except (EndOfFile, struct.error):
            pass
    return messages


def indexed_messages(path):
    """Return the summary and, in file order, ``(topic, log, publish, sequence, data)``."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        messages = [(channel.topic, m.log_time, m.publish_time, m.sequence, m.data)
                    for _, channel, m in reader.iter_messages(log_time_order=False)]
    return summary, messages


def message_tuples(messages):
    return [(m.log_time, m.publish_time, m.sequence, m.data) for m in messages]


def unfinished_file(path, clock, seconds, compression='zstd'):
    """
    Write one message per 0.25 s of ``clock`` for ``seconds``, on two channels; do not finish.

    The message at each whole second is the last of a chunk: 5 messages in the first chunk,
    4 in each next one; the messages after the last whole second stay unwritten.
    """
    mcap = McapFile(path, compression=compression, now=clock)
    schema = mcap.register_schema('test/msg/Bytes', 'ros2msg', b'uint8[] data\n')
    channels = [mcap.register_channel(topic, 'cdr', schema) for topic in ('/a', '/b')]
    for k in range(int(seconds * 4)):
        clock.now = 0.25 * k
        mcap.add_message(channels[k % 2], 1000 + k, b'message %d' % k, 2000 + k, sequence=k)
    mcap.close()


def test_a_chunk_reaches_the_disk_once_a_second_has_passed(tmp_path, monkeypatch):
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(mcap_file.os, 'fsync', lambda fd: synced.append(fd) or real_fsync(fd))
    clock = FakeClock()
    path = tmp_path / 'timed.mcap'
    mcap = McapFile(path, now=clock)
    try:
        schema = mcap.register_schema('test/msg/Bytes', 'ros2msg', b'uint8[] data\n')
        channel = mcap.register_channel('/a', 'cdr', schema)
        # The header is on disk from the start.
        header_only = path.stat().st_size
        assert header_only > 8 and len(synced) == 1
        assert stream_messages(path) == []
        for k in range(10):
            clock.now = 0.1 * k
            mcap.add_message(channel, k, b'%d' % k, k)
        assert mcap.seconds_to_sync() == pytest.approx(0.1)
        assert path.stat().st_size == header_only and len(synced) == 1

        clock.now = 1.0
        mcap.add_message(channel, 10, b'10', 10)
        assert len(synced) == 2
        records = stream_records(path)
        kinds = [type(record) for record, _ in records]
        assert kinds.count(Chunk) == 1 and kinds[-1] is MessageIndex
        # The file ends with the last complete record: nothing is left in a buffer.
        assert records[-1][1] == path.stat().st_size
        assert [m.log_time for m in stream_messages(path)] == list(range(11))
        assert mcap.seconds_to_sync() == pytest.approx(1.0)

        # Topics silent until the period ends: the writer's wake-up closes the chunk.
        clock.now = 1.5
        mcap.add_message(channel, 11, b'11', 11)
        mcap.sync_if_due()
        assert len(stream_messages(path)) == 11 and len(synced) == 2
        clock.now = 2.0
        assert mcap.seconds_to_sync() == 0.0
        mcap.sync_if_due()
        assert len(synced) == 3
        assert [m.log_time for m in stream_messages(path)] == list(range(12))
    finally:
        mcap.close()


def test_recover_an_unfinished_file_and_one_cut_inside_a_chunk(tmp_path):
    crashed = tmp_path / 'crashed.mcap'
    unfinished_file(crashed, FakeClock(), seconds=3)
    records = stream_records(crashed)
    chunks = [end for record, end in records if isinstance(record, Chunk)]
    assert len(chunks) == 2

    recovery = recover(crashed, tmp_path / 'whole.mcap')
    assert not recovery.finished and not recovery.truncated
    assert recovery.messages == {'/a': 5, '/b': 4}
    summary, whole = indexed_messages(tmp_path / 'whole.mcap')
    assert summary is not None and summary.statistics.message_count == 9
    assert [m[1:] for m in whole] == message_tuples(stream_messages(crashed))
    assert {schema.name for schema in summary.schemas.values()} == {'test/msg/Bytes'}

    # Cut inside the second chunk: only the first one is recoverable.
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(crashed.read_bytes()[:chunks[1] - 10])
    before_second = max(end for _, end in records if end < chunks[1])
    recovery = recover(cut, tmp_path / 'first.mcap')
    assert recovery.truncated and recovery.dropped_bytes == chunks[1] - 10 - before_second
    assert recovery.messages == {'/a': 3, '/b': 2}
    summary, first = indexed_messages(tmp_path / 'first.mcap')
    assert summary is not None and first == whole[:5]


def test_recovering_a_finished_file_gives_the_same_messages(tmp_path):
    clock = FakeClock()
    intact = tmp_path / 'intact.mcap'
    mcap = McapFile(intact, now=clock)
    schema = mcap.register_schema('test/msg/Bytes', 'ros2msg', b'uint8[] data\n')
    channel = mcap.register_channel('/a', 'cdr', schema, {'origin': 'test'})
    for k in range(30):
        clock.now = 0.1 * k
        mcap.add_message(channel, 10 * k, bytes([k]) * k, 5 * k, sequence=k)
    mcap.finish()

    recovery = recover(intact, tmp_path / 'copy.mcap')
    assert recovery.finished and not recovery.truncated
    assert recovery.messages == {'/a': 30}
    summary, copied = indexed_messages(tmp_path / 'copy.mcap')
    assert copied == indexed_messages(intact)[1]
    assert [channel.metadata for channel in summary.channels.values()] == [{'origin': 'test'}]


def test_lqrfl_recover_prints_what_it_recovered(tmp_path, capsys):
    crashed = tmp_path / 'crashed.mcap'
    unfinished_file(crashed, FakeClock(), seconds=3)
    crashed.write_bytes(crashed.read_bytes()[:-5])
    assert main(['recover', str(crashed), str(tmp_path / 'out.mcap')]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f'recovered 9 messages from {crashed} into {tmp_path / "out.mcap"}'
    assert lines[1:3] == ['  /a: 5', '  /b: 4']
    assert lines[3].startswith('the input was truncated: its last ')


def _zero_inside_chunk(path, out, which, count=10):
    """Write ``path`` into ``out`` with ``count`` bytes zeroed at the end of chunk ``which``."""
    records = stream_records(path)
    ends = [end for record, end in records if isinstance(record, Chunk)]
    data = bytearray(path.read_bytes())
    # The last bytes of a chunk record are its (compressed) data.
    data[ends[which] - count - 5:ends[which] - 5] = bytes(count)
    out.write_bytes(data)
    starts = [max(end for _, end in records if end < chunk_end) for chunk_end in ends]
    return starts[which]


@pytest.mark.parametrize('compression', ['zstd', 'none'])
def test_a_corrupt_chunk_is_not_copied_and_what_it_held_is_reported(tmp_path, compression):
    # Uncompressed, the zeroed bytes are garbage only the CRC finds; compressed, the chunk
    # may also fail to decompress.
    crashed = tmp_path / 'crashed.mcap'
    unfinished_file(crashed, FakeClock(), seconds=4, compression=compression)
    whole = recover(crashed, tmp_path / 'whole.mcap')
    assert whole.intact and whole.messages == {'/a': 7, '/b': 6}
    intact = indexed_messages(tmp_path / 'whole.mcap')[1]

    corrupt = tmp_path / 'corrupt.mcap'
    offset = _zero_inside_chunk(crashed, corrupt, which=1)
    recovery = recover(corrupt, tmp_path / 'out.mcap')
    assert not recovery.intact and not recovery.truncated
    assert [chunk.offset for chunk in recovery.corrupt_chunks] == [offset]
    reason = recovery.corrupt_chunks[0].reason
    assert 'CRC' in reason if compression == 'none' else reason
    # Chunks of 5, 4 and 4 messages, alternating /a and /b: the second is dropped whole.
    assert recovery.messages == {'/a': 5, '/b': 4}
    assert recovery.lost == {'/a': 2, '/b': 2}
    summary, copied = indexed_messages(tmp_path / 'out.mcap')
    assert summary.statistics.message_count == 9
    assert copied == intact[:5] + intact[9:]


def test_messages_on_channels_only_a_corrupt_chunk_defined_are_counted_lost(tmp_path):
    crashed = tmp_path / 'crashed.mcap'
    unfinished_file(crashed, FakeClock(), seconds=3)
    corrupt = tmp_path / 'corrupt.mcap'
    _zero_inside_chunk(crashed, corrupt, which=0)
    recovery = recover(corrupt, tmp_path / 'out.mcap')
    assert len(recovery.corrupt_chunks) == 1 and recovery.messages == {}
    # The channels were defined in the first chunk only: they are named by their ids.
    assert recovery.lost == {'channel 1': 5, 'channel 2': 4}


def test_lqrfl_recover_names_corrupt_chunks_and_exits_1(tmp_path, capsys):
    crashed = tmp_path / 'crashed.mcap'
    unfinished_file(crashed, FakeClock(), seconds=4)
    corrupt = tmp_path / 'corrupt.mcap'
    offset = _zero_inside_chunk(crashed, corrupt, which=1, count=100)
    assert main(['recover', str(corrupt), str(tmp_path / 'out.mcap')]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith('recovered 9 messages')
    at = lines.index('the input is corrupt: 1 chunk(s) failed their check and were not copied')
    assert lines[at + 1].startswith(f'  the chunk at byte {offset}: ')
    assert lines[at + 2:] == ['4 messages were lost:', '  /a: 2', '  /b: 2']


@pytest.mark.parametrize('case', ['missing', 'empty', 'not_mcap', 'same_file', 'same_by_link',
                                  'directory_cannot_be_made', 'input_is_directory'])
def test_lqrfl_recover_bad_input_is_one_line_and_exit_2(tmp_path, capsys, case):
    good = tmp_path / 'good.mcap'
    unfinished_file(good, FakeClock(), seconds=2)
    (tmp_path / 'empty.mcap').write_bytes(b'')
    (tmp_path / 'text.mcap').write_text('not an mcap file\n')
    (tmp_path / 'link.mcap').symlink_to(good)
    out = tmp_path / 'out.mcap'
    argv, reason = {
        'missing': ([tmp_path / 'missing.mcap', out], 'No such file'),
        'empty': ([tmp_path / 'empty.mcap', out], 'is not an MCAP file: it is empty'),
        'not_mcap': ([tmp_path / 'text.mcap', out], 'does not start with the MCAP magic'),
        'same_file': ([good, good], 'is the input file'),
        'same_by_link': ([good, tmp_path / 'link.mcap'], 'is the input file'),
        'directory_cannot_be_made': ([good, tmp_path / 'good.mcap' / 'new' / 'out.mcap'],
                                     'cannot create the directory'),
        'input_is_directory': ([tmp_path, out], 'Is a directory'),
    }[case]
    before = good.read_bytes()
    assert main(['recover', *map(str, argv)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('lqrfl recover: error: '), lines
    assert reason in lines[0]
    assert not out.exists()
    assert good.read_bytes() == before


def _recorded_span(path):
    """Return the seconds between the first and last receive time ``path`` holds on disk."""
    if not path.exists():
        return 0.0
    times = [m.log_time for m in stream_messages(path)]
    return (max(times) - min(times)) * 1e-9 if times else 0.0


@pytest.mark.ros
@pytest.mark.slow
def test_a_recording_killed_with_sigkill_is_recovered(tmp_path, capsys):
    path = tmp_path / 'crashed.mcap'
    log_path = tmp_path / 'lqrfl_run.log'
    # Everything the killed process leaves is in tmp_path: its params directory, and no
    # shared-memory segments of Fast DDS's default transport.
    env = dict(os.environ, TMPDIR=str(tmp_path), FASTDDS_BUILTIN_TRANSPORTS='UDPv4')
    with open(log_path, 'w') as log:
        child = subprocess.Popen(
            [sys.executable, '-m', 'lqrfl_ros.cli.main', 'run', '--mode', 'lockstep',
             '--record', str(path)],
            cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + RECORDING_TIMEOUT
        while _recorded_span(path) < RECORDED_SPAN:
            assert child.poll() is None, log_path.read_text()
            assert time.monotonic() < deadline, log_path.read_text()
            time.sleep(0.2)
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=30)
        assert child.returncode == -signal.SIGKILL
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()

    crashed = stream_messages(path)
    assert crashed and (crashed[-1].log_time - crashed[0].log_time) * 1e-9 >= RECORDED_SPAN
    out = tmp_path / 'recovered.mcap'
    assert main(['recover', str(path), str(out)]) == 0
    assert f'recovered {len(crashed)} messages' in capsys.readouterr().out
    summary, recovered = indexed_messages(out)
    assert summary is not None and summary.statistics.message_count == len(crashed)
    assert [m[1:] for m in recovered] == message_tuples(crashed)

    states = 0
    with open(out, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=['/joint_states']):
            assert list(msg.name) == ['joint1', 'joint2']
            values = [*msg.position, *msg.velocity, *msg.effort]
            assert len(values) == 6 and all(map(math.isfinite, values))
            states += 1
    assert states > 0


def test_lqrfl_recover_creates_the_directories_of_its_output(tmp_path):
    good = tmp_path / 'good.mcap'
    unfinished_file(good, FakeClock(), seconds=2)
    out = tmp_path / 'new' / 'dir' / 'out.mcap'
    assert main(['recover', str(good), str(out)]) == 0
    assert make_reader(open(out, 'rb')).get_summary() is not None
