"""The files of one recording, on the writer's side: the commands of writer.py's McapRecorder applied in order
(`McapFiles.apply`) to mcap's Writer (_mcap_adapter.BatchWriter) on an unbuffered append-only file, each chunk
handed to the OS and fsync'ed, a new file once a split is due (what every file begins with written again), and
the summary, indexes and footer at the end.

Commands: ('chunk', OpenChunk), ('flush', threading.Event set when done), ('rotate',) (the time split), and the
preamble of every file: ('schema', id, name, text), ('channel', id, topic, schema id, metadata),
('metadata', name, data), ('attachment', name, media type, data, log time, create time).
"""
import os
from typing import List, Optional

from mcap.writer import LIBRARY_IDENTIFIER as _MCAP_LIBRARY
from mcap.writer import CompressionType

from ._mcap_adapter import BatchWriter
from .open_chunk import OpenChunk

PROFILE = 'ros2'
LIBRARY = f'catenary_ros.recording; {_MCAP_LIBRARY}'
COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4, 'none': CompressionType.NONE}


class RecordingError(RuntimeError):
    """Recording cannot go on (bad option, file exists, disk error in the writer thread)."""


def split_path(path: str, index: int) -> str:
    """Name of the index-th file of a split recording: run.mcap, run_1.mcap, run_2.mcap ..."""
    if index == 0:
        return path
    stem, ext = os.path.splitext(path)
    return f'{stem}_{index}{ext or ".mcap"}'


class _AppendFile:
    """Unbuffered append-only file for mcap's Writer: every chunk it writes reaches the OS."""

    def __init__(self, path: str):
        try:
            self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            raise RecordingError(f'{path}: file exists, not overwriting a recording') from None
        except OSError as exc:
            raise RecordingError(f'{path}: cannot create: {exc.strerror}') from None
        self.path = path
        self.size = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            done = os.write(self.fd, view)
            view = view[done:]
            self.size += done
        return len(data)

    def tell(self) -> int:
        return self.size

    def flush(self) -> None:
        pass

    def sync(self) -> None:
        os.fsync(self.fd)

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


class McapFiles:
    """The file being written (opened at once: `path`) and those before it. Only one thread uses it (the
    recorder's writer thread, or the caller in inline mode). `options` is the recorder's RecorderOptions."""

    def __init__(self, path: str, options):
        self.options = options
        self._base_path = path
        self.paths: List[str] = []
        self.writer: Optional[BatchWriter] = None
        self._file: Optional[_AppendFile] = None
        self._preamble: list = []    # what every split file begins with (schemas, channels, ...), in order
        self._bytes_finished_files = 0
        self._synced_size = 0
        self._open_file(path)

    @property
    def bytes_written(self) -> int:
        """Bytes handed to the OS so far, all files together."""
        return self._bytes_finished_files + (self._file.size if self._file else 0)

    def apply(self, command, pause=None) -> None:
        """One command (module docstring); `pause` between the blocks of a chunk (BatchWriter.add_chunk)."""
        kind = command[0]
        if kind == 'chunk':
            self.write_chunk(command[1], pause)
        elif kind == 'flush':
            self.writer.flush()
            self._sync()
            command[1].set()
        elif kind == 'rotate':
            self.rotate()
        else:       # written now and at the start of every later file
            self._preamble.append(command)
            self._apply_preamble(command)

    def write_chunk(self, chunk: OpenChunk, pause=None) -> None:
        """One sealed chunk (a new file first if the size split is due); `pause` between its blocks
        (BatchWriter.add_chunk)."""
        opts = self.options
        if opts.split_size_bytes is not None and self._file.size >= opts.split_size_bytes:
            self.rotate()
        self.writer.add_chunk(chunk, pause=pause)
        self._sync()

    def rotate(self) -> None:
        """Finish the current file and go on in the next one of the split (split_path)."""
        self.writer.finish()
        self._sync(force=True)
        self.close()
        self._open_file(split_path(self._base_path, len(self.paths)))
        for command in self._preamble:
            self._apply_preamble(command)

    def finish(self) -> None:
        """The summary, indexes and footer of the current file, on disk (the file stays open: close())."""
        if self.writer is not None:
            self.writer.finish()
            self._sync(force=True)

    def close(self) -> None:
        if self._file is not None:
            self._bytes_finished_files += self._file.size
            self._file.close()
            self._file = None
            self.writer = None

    def _apply_preamble(self, command) -> None:
        kind, writer = command[0], self.writer
        if kind == 'schema':
            _, schema_id, name, text = command
            got = writer.register_schema(name=name, encoding='ros2msg', data=text)
            assert got == schema_id, (got, schema_id)
        elif kind == 'channel':
            _, channel_id, topic, schema_id, metadata = command
            got = writer.register_channel(topic=topic, message_encoding='cdr',
                                          schema_id=schema_id, metadata=metadata)
            assert got == channel_id, (got, channel_id)
        elif kind == 'metadata':
            writer.add_metadata(command[1], command[2])
        elif kind == 'attachment':
            _, name, media_type, data, log_time, create_time = command
            writer.add_attachment(create_time=create_time, log_time=log_time, name=name,
                                  media_type=media_type, data=data)

    def _sync(self, force: bool = False) -> None:
        if self._file.size != self._synced_size or force:
            if self.options.fsync:
                self._file.sync()
            self._synced_size = self._file.size

    def _open_file(self, path: str) -> None:
        self._file = _AppendFile(path)
        self.paths.append(path)
        self.writer = BatchWriter(self._file, chunk_size=int(self.options.chunk_size_bytes),
                                  compression=COMPRESSION[self.options.compression],
                                  index_spill_dir=os.path.dirname(os.path.abspath(path)))
        self.writer.start(profile=PROFILE, library=LIBRARY)
        self._synced_size = 0
