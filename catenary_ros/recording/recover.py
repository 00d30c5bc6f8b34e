"""Rebuild a valid, indexed MCAP file from a truncated or damaged one.

Everything that can be read is kept: schemas, channels, every message of every complete
(CRC-valid) chunk, metadata and attachments, with the original times and sequence numbers.
The result is written with mcap's Writer, so it has a fresh summary, statistics and indexes.
"""
import dataclasses
import os
from typing import Optional

from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from .scan import ScanReport, iter_records


class RecoverError(RuntimeError):
    """Nothing could be recovered (not an MCAP file, unwritable output ...)."""


@dataclasses.dataclass
class RecoverResult:
    source: str
    output: str
    scan: ScanReport
    messages: int = 0
    schemas: int = 0
    channels: int = 0
    metadata: int = 0
    attachments: int = 0
    orphan_messages: int = 0   # messages whose channel definition was lost with a chunk

    def text(self) -> str:
        state = 'complete' if self.scan.complete else f'damaged: {self.scan.problem}'
        text = (f'{self.source} ({state}): recovered {self.messages} messages on '
                f'{self.channels} channels, {self.metadata} metadata, {self.attachments} '
                f'attachments into {self.output} ({self.scan.readable_text()})')
        if self.orphan_messages:
            text += f'; {self.orphan_messages} messages dropped (their channel was lost)'
        return text


def default_output_path(source: str) -> str:
    stem, ext = os.path.splitext(source)
    return f'{stem}.recovered{ext or ".mcap"}'


def recover(source, output: Optional[str] = None, chunk_size_bytes: int = 1024 * 1024,
            overwrite: bool = False) -> RecoverResult:
    source = os.fspath(source)
    output = os.fspath(output) if output is not None else default_output_path(source)
    if not os.path.isfile(source):
        raise RecoverError(f'{source}: no such file')
    if os.path.abspath(source) == os.path.abspath(output):
        raise RecoverError(f'{source}: output must differ from the input file')
    if os.path.exists(output) and not overwrite:
        raise RecoverError(f'{output}: exists (choose another -o, or remove it)')
    report = ScanReport(path=source)
    records = iter_records(source, report)
    first = next(records, None)
    if not isinstance(first, Header):
        what = report.problem or 'does not start with an MCAP header record'
        raise RecoverError(f'{source}: {what}; nothing to recover ({report.readable_text()})')
    result = RecoverResult(source=source, output=output, scan=report)
    tmp = output + '.part'
    try:
        with open(tmp, 'wb') as stream:
            writer = Writer(stream, chunk_size=chunk_size_bytes,
                            compression=CompressionType.ZSTD)
            writer.start(profile=first.profile, library=first.library)
            _copy(records, writer, result)
            writer.finish()
        os.replace(tmp, output)
    except OSError as exc:
        raise RecoverError(f'{output}: cannot write: {exc.strerror or exc}') from None
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return result


def _copy(records, writer: Writer, result: RecoverResult) -> None:
    schema_ids = {0: 0}     # source id -> output id
    channel_ids = {}
    for record in records:
        if isinstance(record, Message):
            channel_id = channel_ids.get(record.channel_id)
            if channel_id is None:
                result.orphan_messages += 1
                continue
            writer.add_message(channel_id=channel_id, log_time=record.log_time,
                               data=record.data, publish_time=record.publish_time,
                               sequence=record.sequence)
            result.messages += 1
        elif isinstance(record, Schema):
            if record.id not in schema_ids:
                schema_ids[record.id] = writer.register_schema(
                    name=record.name, encoding=record.encoding, data=record.data)
                result.schemas += 1
        elif isinstance(record, Channel):
            if record.id not in channel_ids and record.schema_id in schema_ids:
                channel_ids[record.id] = writer.register_channel(
                    topic=record.topic, message_encoding=record.message_encoding,
                    schema_id=schema_ids[record.schema_id], metadata=dict(record.metadata))
                result.channels += 1
        elif isinstance(record, Metadata):
            writer.add_metadata(record.name, dict(record.metadata))
            result.metadata += 1
        elif isinstance(record, Attachment):
            writer.add_attachment(create_time=record.create_time, log_time=record.log_time,
                                  name=record.name, media_type=record.media_type,
                                  data=record.data)
            result.attachments += 1
