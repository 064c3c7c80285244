"""Checks perpetua's message encodings against independent implementations.

Reads JSON lines written by tests/msgs_interop.rs, one per sample value:
{"type": ROS type name, "schema": ros2msg schema text, "value": the value
as JSON, "cdr": the Rust CDR bytes in hex}. For each it checks that
  - the rosbags package, with the types built from the .msg/.srv/.action
    files under msgs/ and its own ROS 2 Jazzy store for the standard types,
    encodes the same value to the same bytes and decodes the Rust bytes to
    the same value;
  - mcap-ros2-support parses the schema text and decodes the Rust bytes to
    the same value.
It also checks that the standard definitions perpetua carries
(msgs/rust/standard) match rosbags' Jazzy store field by field.
Prints 'N passed, M failed' and exits non-zero on any failure.
"""

import json
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from compare import same  # noqa: E402

import numpy as np
from mcap_ros2._dynamic import generate_dynamic
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.base import Nodetype

MSGS = pathlib.Path(sys.argv[2])


def sections(text):
    out = [[]]
    for line in text.splitlines():
        if line.strip() == '---':
            out.append([])
        else:
            out[-1].append(line)
    return ['\n'.join(s) + '\n' for s in out]


def perpetua_types():
    types = {}
    for f in sorted((MSGS / 'msg').glob('*.msg')):
        types.update(get_types_from_msg(f.read_text(), f'perpetua_msgs/msg/{f.stem}'))
    for kind, names in (('srv', ('Request', 'Response')), ('action', ('Goal', 'Result', 'Feedback'))):
        for f in sorted((MSGS / kind).glob(f'*.{kind}')):
            for name, text in zip(names, sections(f.read_text()), strict=True):
                full = f'perpetua_msgs/{kind}/{f.stem}_{name}'
                # rosbags files a srv section under pkg/srv/msg/Name: keep ROS's name.
                (definition,) = get_types_from_msg(text, full).values()
                types[full] = definition
    # The standard services perpetua carries: rosbags' store has no srv
    # types, so their parts are registered from the same files (their
    # messages are checked against the store by check_standard).
    for f in sorted((MSGS / 'rust' / 'standard').glob('*/srv/*.srv')):
        pkg = f.parent.parent.name
        for name, text in zip(('Request', 'Response'), sections(f.read_text()), strict=True):
            full = f'{pkg}/srv/{f.stem}_{name}'
            text = '\n'.join(_qualify(line, pkg) for line in text.splitlines()) + '\n'
            (definition,) = get_types_from_msg(text, full).values()
            types[full] = definition
    return types


def _qualify(line, pkg):
    """A field of a same-package type, spelled pkg/Type as rosbags needs it."""
    parts = line.split()
    if parts and not line.lstrip().startswith('#') and '/' not in parts[0] and parts[0][0].isupper():
        return line.replace(parts[0], f'{pkg}/{parts[0]}', 1)
    return line


def check_standard(store, failures):
    checked = 0
    for f in sorted((MSGS / 'rust' / 'standard').glob('*/msg/*.msg')):
        name = f'{f.parent.parent.name}/msg/{f.stem}'
        ours = get_types_from_msg(f.read_text(), name)[name]
        theirs = store.fielddefs[name]
        checked += 1
        if ours[1] != theirs[1] or [c[:2] for c in ours[0]] != [c[:2] for c in theirs[0]]:
            failures.append(f'{name}: msgs/rust/standard differs from ROS 2 Jazzy: {ours} != {theirs}')
    return checked


def build(store, typename, value):
    """A rosbags message object of typename from its JSON value."""
    cls = store.types[typename]
    kwargs = {}
    for fname, (node, desc) in store.fielddefs[typename][1]:
        v = value[fname]
        kwargs[fname] = build_field(store, node, desc, v)
    return cls(**kwargs)


def build_field(store, node, desc, v):
    if node == Nodetype.BASE:
        return v
    if node == Nodetype.NAME:
        return build(store, desc, v)
    (sub_node, sub_desc), _ = desc
    if sub_node == Nodetype.BASE and sub_desc[0] != 'string':
        return np.array(v, dtype=sub_desc[0].replace('byte', 'uint8').replace('char', 'uint8'))
    return [build_field(store, sub_node, sub_desc, x) for x in v]


def main():
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(perpetua_types())
    failures = []
    passed = check_standard(store, failures)
    decoders = {}
    for line in pathlib.Path(sys.argv[1]).read_text().splitlines():
        rec = json.loads(line)
        typename, value, rust = rec['type'], rec['value'], bytes.fromhex(rec['cdr'])
        what = f'{typename} {json.dumps(value)[:120]}'
        try:
            theirs = store.serialize_cdr(build(store, typename, value), typename)
            if bytes(theirs) != rust:
                failures.append(f'{what}: rosbags encodes {bytes(theirs).hex()}, Rust {rust.hex()}')
                continue
            if not same(store.deserialize_cdr(rust, typename), value):
                failures.append(f'{what}: rosbags decodes the Rust bytes to another value')
                continue
            if typename not in decoders:
                decoders[typename] = generate_dynamic(typename, rec['schema'])
            decoded = decoders[typename][typename](rust)
            if not same(decoded, value):
                failures.append(f'{what}: mcap-ros2-support decodes the Rust bytes to {decoded}')
                continue
            passed += 1
        except Exception as e:  # noqa: BLE001 - every failure is reported
            failures.append(f'{what}: {type(e).__name__}: {e}')
    for f in failures[:30]:
        print('FAIL', f)
    print(f'{passed} passed, {len(failures)} failed')
    sys.exit(1 if failures else 0)


main()
