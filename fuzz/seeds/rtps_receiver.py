"""Writes the seed corpus of the rtps_receiver fuzz target.

Each seed is a fuzz input of rustdds::fuzz::Receiver::run: records of a
flag byte (bit 0: the bytes are submessages from the remote participant,
behind a valid header; bit 1: fire the timers after), a 16-bit little-endian
length and the bytes. The seeds are the datagrams captured from a running
graph (corpus/rtps_message, as whole datagrams) and exchanges that a matched
remote participant would have with the receiver's endpoints: data, fragments,
heartbeats, gaps, acknowledgements and repair requests. The entity ids are
those of patches/rustdds/src/fuzz.rs.

Run from fuzz/: python3 seeds/rtps_receiver.py
"""

import hashlib
import os
import struct

OWN_PREFIX = b"perpetua-own"
RELIABLE_READER = bytes([0, 0, 1, 0x07])
REMOTE_RELIABLE_WRITER = bytes([0, 0, 1, 0x02])
BEST_EFFORT_READER = bytes([0, 0, 2, 0x04])
REMOTE_BEST_EFFORT_WRITER = bytes([0, 0, 2, 0x03])
RELIABLE_WRITER = bytes([0, 0, 3, 0x02])
REMOTE_RELIABLE_READER = bytes([0, 0, 3, 0x07])
SEDP_PUBLICATIONS_READER = bytes([0, 0, 3, 0xC7])
SEDP_PUBLICATIONS_WRITER = bytes([0, 0, 3, 0xC2])
SPDP_READER = bytes([0, 1, 0, 0xC7])
SPDP_WRITER = bytes([0, 1, 0, 0xC2])

FROM_REMOTE, FIRE_TIMERS = 1, 2


def submessage(kind, flags, body):
    return struct.pack("<BBH", kind, flags | 1, len(body)) + body


def sn(n):
    return struct.pack("<iI", n >> 32, n & 0xFFFFFFFF)


def bitmap(base_bytes, bits, width):
    words = [0] * ((width + 31) // 32)
    for b in bits:
        words[b // 32] |= 1 << (31 - b % 32)
    return base_bytes + struct.pack("<I", width) + b"".join(struct.pack("<I", w) for w in words)


def data(reader, writer, n, payload, key_flag=False):
    body = struct.pack("<HH", 0, 16) + reader + writer + sn(n) + b"\x00\x01\x00\x00" + payload
    return submessage(0x15, 0x04, body)


def data_frag(reader, writer, n, start, frags, frag_size, sample_size):
    payload = bytes(range(256)) * (frag_size * len(frags) // 256 + 1)
    payload = payload[: frag_size * len(frags)]
    body = (struct.pack("<HH", 0, 28) + reader + writer + sn(n)
            + struct.pack("<IHHI", start, len(frags), frag_size, sample_size) + payload)
    return submessage(0x16, 0, body)


def heartbeat(reader, writer, first, last, count, final=False):
    return submessage(0x07, 2 if final else 0, reader + writer + sn(first) + sn(last) + struct.pack("<i", count))


def gap(reader, writer, start, base, bits, width):
    return submessage(0x08, 0, reader + writer + sn(start) + bitmap(sn(base), bits, width))


def acknack(reader, writer, base, bits, width, count):
    return submessage(0x06, 2, reader + writer + bitmap(sn(base), bits, width) + struct.pack("<i", count))


def nack_frag(reader, writer, n, base, bits, width, count):
    body = reader + writer + sn(n) + bitmap(struct.pack("<I", base), bits, width) + struct.pack("<i", count)
    return submessage(0x12, 0, body)


def heartbeat_frag(reader, writer, n, last_frag, count):
    return submessage(0x13, 0, reader + writer + sn(n) + struct.pack("<Ii", last_frag, count))


def info_ts(seconds):
    return submessage(0x09, 0, struct.pack("<iI", seconds, 0))


def info_dst(prefix):
    return submessage(0x0E, 0, prefix)


def info_reply_loopback(port):
    locator = struct.pack("<iI", 1, port) + bytes(12) + bytes([127, 0, 0, 1])
    return submessage(0x0F, 0, struct.pack("<I", 1) + locator)


def record(flags, body):
    return bytes([flags]) + struct.pack("<H", len(body)) + body


def remote(*submessages, timers=False):
    return record(FROM_REMOTE | (FIRE_TIMERS if timers else 0), b"".join(submessages))


R, W = RELIABLE_READER, REMOTE_RELIABLE_WRITER
seeds = {
    "reliable_data_with_a_hole": [
        remote(info_dst(OWN_PREFIX), info_ts(1), data(R, W, 1, b"\x01" * 8)),
        remote(data(R, W, 3, b"\x03" * 8), heartbeat(R, W, 1, 3, 1), timers=True),
        remote(gap(R, W, 2, 3, [], 0), heartbeat(R, W, 1, 3, 2, final=True), timers=True),
    ],
    "best_effort_data": [
        remote(data(BEST_EFFORT_READER, REMOTE_BEST_EFFORT_WRITER, n, bytes([n]) * 12))
        for n in (1, 2, 5, 4)
    ],
    "reliable_fragments": [
        remote(data_frag(R, W, 1, 1, [1, 2], 256, 1000)),
        remote(data_frag(R, W, 1, 4, [4], 256, 1000), heartbeat_frag(R, W, 1, 4, 1), timers=True),
        remote(data_frag(R, W, 1, 3, [3], 256, 1000), heartbeat(R, W, 1, 1, 3)),
    ],
    "best_effort_fragments": [
        remote(data_frag(BEST_EFFORT_READER, REMOTE_BEST_EFFORT_WRITER, n, f, [f], 512, 1500))
        for n in (1, 2) for f in (1, 3, 2)
    ],
    "repairs_requested": [
        remote(info_reply_loopback(7400), acknack(RELIABLE_WRITER, REMOTE_RELIABLE_READER, 1, [0, 2], 4, 1), timers=True),
        remote(nack_frag(RELIABLE_WRITER, REMOTE_RELIABLE_READER, 3, 1, [0, 5, 15], 16, 1), timers=True),
        remote(acknack(RELIABLE_WRITER, REMOTE_RELIABLE_READER, 5, [], 0, 2), timers=True),
    ],
    "discovery_heartbeats": [
        remote(heartbeat(SEDP_PUBLICATIONS_READER, SEDP_PUBLICATIONS_WRITER, 1, 4, 1), timers=True),
        remote(data(SEDP_PUBLICATIONS_READER, SEDP_PUBLICATIONS_WRITER, 1, b"\x02\x00\x00\x00\x01\x00\x00\x00")),
        remote(data_frag(SPDP_READER, SPDP_WRITER, 1, 1, [1], 256, 600)),
    ],
}

here = os.path.dirname(os.path.abspath(__file__))
captures = os.path.join(here, "..", "corpus", "rtps_message")
out = os.path.join(here, "..", "corpus", "rtps_receiver")
os.makedirs(out, exist_ok=True)
for name, records in seeds.items():
    with open(os.path.join(out, name), "wb") as f:
        f.write(b"".join(records))
# The captured datagrams, eight to a seed, as they came.
captured = sorted(os.listdir(captures))
for i in range(0, len(captured), 8):
    chunk = b"".join(record(FIRE_TIMERS, open(os.path.join(captures, c), "rb").read()[:65535])
                     for c in captured[i:i + 8])
    with open(os.path.join(out, "captured_" + hashlib.sha1(chunk).hexdigest()[:16]), "wb") as f:
        f.write(chunk)
