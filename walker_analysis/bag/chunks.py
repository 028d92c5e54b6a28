"""An MCAP chunk record, read by hand: its uncompressed, CRC-checked records, and their messages.

One place for what the reader (walker_analysis.bag.mcapfile), the checker (verify) and the
salvage scan all do with a chunk's bytes: parse its header, decompress (zstd, lz4 or none), check
the size and the CRC (:func:`chunk_records`), and cut the message records out of the result with
one struct unpack each (:func:`chunk_messages`), where mcap's breakup_chunk reads every field
through a stream object and builds a dataclass per record.
"""

from __future__ import annotations

import struct
import zlib
from typing import NamedTuple

from mcap.opcode import Opcode

RECORD_PREFIX = struct.Struct("<BQ")  # opcode, length of every MCAP record
_CHUNK_FIXED = struct.Struct("<QQQII")  # start, end, uncompressed size, uncompressed crc, len(compression)
MESSAGE_FIELDS = struct.Struct("<HIQQ")  # a Message record's channel id, sequence, log and publish time


class ChunkDamage(Exception):  # noqa: N818 - a finding, not a failure: the message is the reason
    """What is wrong with a chunk."""


def _decompress(compression: str, payload: bytes, size: int) -> bytes:
    if compression == "":
        return payload
    if compression == "zstd":
        import zstandard

        return bytes(zstandard.decompress(payload, max_output_size=size))
    if compression == "lz4":
        import lz4.frame

        return bytes(lz4.frame.decompress(payload))
    raise ChunkDamage(f"unknown compression {compression!r}")


def chunk_records(raw: bytes, record_length: int) -> bytes:
    """The uncompressed, CRC-checked records of the chunk record ``raw`` (record prefix included,
    ``record_length`` bytes; message indexes may follow). Raises ChunkDamage or a DECODE_ERROR."""
    at = RECORD_PREFIX.size
    _start, _end, size, crc, name_length = _CHUNK_FIXED.unpack_from(raw, at)
    at += _CHUNK_FIXED.size
    compression = raw[at : at + name_length].decode("utf-8")
    at += name_length
    (length,) = struct.unpack_from("<Q", raw, at)
    at += 8
    if at + length > record_length:
        raise ChunkDamage(f"its data ({length} bytes) runs past the record ({record_length} bytes)")
    data = _decompress(compression, raw[at : at + length], size)
    if len(data) != size:
        raise ChunkDamage(f"{len(data)} bytes uncompressed, the header says {size}")
    if crc != 0 and zlib.crc32(data) != crc:
        raise ChunkDamage(f"CRC mismatch: stored {crc:#010x}, computed {zlib.crc32(data):#010x}")
    return data


class ChunkMessage(NamedTuple):
    """A Message record of a chunk (the fields of mcap.records.Message, without its dataclass)."""

    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


def chunk_messages(data: bytes) -> list[ChunkMessage]:
    """The Message records of a chunk's records ``data`` (:func:`chunk_records`), in order;
    schemas, channels and unknown records skipped.

    One struct unpack per record over the decompressed bytes: mcap's breakup_chunk reads each
    field through a stream object and builds a dataclass per record, which took a fifth of the CPU
    of `walker analyze` on a 60 s bag (2.0 -> 1.6 s). A record that runs past the chunk's end
    raises ValueError.
    """
    unpack_prefix, unpack_head = RECORD_PREFIX.unpack_from, MESSAGE_FIELDS.unpack_from
    prefix, head = RECORD_PREFIX.size, MESSAGE_FIELDS.size
    out: list[ChunkMessage] = []
    pos, end = 0, len(data)
    while pos < end:
        if end - pos < prefix:
            raise ValueError(f"{end - pos} stray bytes at offset {pos} of the chunk's {end}")
        opcode, length = unpack_prefix(data, pos)
        body = pos + prefix
        nxt = body + length
        if nxt > end:
            raise ValueError(
                f"record 0x{opcode:02x} at offset {pos} of {length} bytes runs past the chunk's end ({end})"
            )
        if opcode == Opcode.MESSAGE:
            if length < head:
                raise ValueError(
                    f"message record at offset {pos} of {length} bytes: at least {head} expected"
                )
            channel, sequence, log_time, publish_time = unpack_head(data, body)
            out.append(ChunkMessage(channel, sequence, log_time, publish_time, data[body + head : nxt]))
        pos = nxt
    return out
