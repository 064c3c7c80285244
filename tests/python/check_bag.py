"""Reads a perpetua bag with independent readers and checks it.

argv[1]: the bag directory; argv[2]: JSON lines {"topic", "log_time",
"value"} of what was recorded (decoded by the Rust side); argv[3]: "complete"
or "torn".
  complete: mcap's indexed reader with mcap-ros2-support decodes every
    message, each equal to the recorded value; rosbags opens the directory
    through its metadata.yaml and sees the same topics, types and counts.
  torn: mcap's streaming reader yields messages up to the torn end (then
    raises), each equal to the recorded value; prints how many.
Prints 'N passed, M failed' and exits non-zero on failure.
"""

import json
import pathlib
import re
import sys

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from compare import same  # noqa: E402

from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory

bag = pathlib.Path(sys.argv[1])
expected = [json.loads(line) for line in pathlib.Path(sys.argv[2]).read_text().splitlines()]
mode = sys.argv[3]
mcap_file = next(bag.glob('*.mcap'))
failures, passed = [], 0


def check(decoded_iter):
    global passed
    n = 0
    for (schema, channel, message, decoded), want in zip(decoded_iter, expected):
        n += 1
        if channel.topic != want['topic'] or message.log_time != want['log_time']:
            failures.append(f'message {n}: {channel.topic}@{message.log_time} != {want["topic"]}@{want["log_time"]}')
        elif not same(decoded, want['value']):
            failures.append(f'message {n} on {channel.topic}: {decoded} != {want["value"]}')
        else:
            passed += 1
    return n


if mode == 'complete':
    with mcap_file.open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        if header.profile != 'ros2':
            failures.append(f'profile {header.profile!r}')
        channel_hashes = {}
        for ch in reader.get_summary().channels.values():
            if 'offered_qos_profiles' not in ch.metadata:
                failures.append(f'{ch.topic}: no offered_qos_profiles')
            # rosbag2 (Jazzy) keeps each topic's REP 2011 type hash in its channel
            channel_hashes[ch.topic] = ch.metadata.get('topic_type_hash', '')
            if not re.fullmatch(r'RIHS01_[0-9a-f]{64}', channel_hashes[ch.topic]):
                failures.append(f'{ch.topic}: topic_type_hash {channel_hashes[ch.topic]!r}')
        n = check(reader.iter_decoded_messages(log_time_order=False))
        if n != len(expected):
            failures.append(f'{n} messages read, {len(expected)} recorded')
    from rosbags.rosbag2 import Reader
    counts = {}
    for e in expected:
        counts[e['topic']] = counts.get(e['topic'], 0) + 1
    with Reader(bag) as r:
        for c in r.connections:
            if c.digest != channel_hashes.get(c.topic):
                failures.append(f'rosbags: {c.topic} type_description_hash {c.digest!r}, MCAP {channel_hashes.get(c.topic)!r}')
            if counts.get(c.topic) != c.msgcount:
                failures.append(f'rosbags: {c.topic} has {c.msgcount}, recorded {counts.get(c.topic)}')
            else:
                passed += 1
        if r.message_count != len(expected):
            failures.append(f'rosbags: {r.message_count} messages, recorded {len(expected)}')
else:
    n = 0
    with mcap_file.open('rb') as f:
        reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        try:
            n = check(reader.iter_decoded_messages(log_time_order=False))
            failures.append('the torn file read to its end without an error')
        except Exception as e:  # noqa: BLE001 - the torn end is expected to raise
            print(f'torn end: {type(e).__name__}')
    print(f'streamed {passed}')

for f in failures[:20]:
    print('FAIL', f)
print(f'{passed} passed, {len(failures)} failed')
sys.exit(1 if failures else 0)
