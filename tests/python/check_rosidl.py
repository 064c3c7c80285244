"""Checks the interface files of msgs/ with ROS 2's own tools (Debian's
rosidl_adapter and rosidl_parser, run with the system Python): each
.msg/.srv/.action translates to IDL as rosidl_generate_interfaces does,
the IDL parses, and every structure's members are, in order, the fields of
the Rust type generated from the same file.

argv[1]: msgs/; argv[2]: JSON lines {"type": ROS name, "fields": [names]}
written by tests/msgs_rosidl.rs from the Rust types.
Prints 'N passed, M failed'; exits non-zero on any failure.
"""

import json
import pathlib
import sys
import tempfile

from rosidl_adapter.action import convert_action_to_idl
from rosidl_adapter.msg import convert_msg_to_idl
from rosidl_adapter.srv import convert_srv_to_idl
from rosidl_parser.definition import Action, Message, Service
from rosidl_parser.parser import parse_idl_file
from rosidl_parser.definition import IdlLocator

msgs = pathlib.Path(sys.argv[1]).resolve()
rust = {}
for line in pathlib.Path(sys.argv[2]).read_text().splitlines():
    rec = json.loads(line)
    rust[rec['type']] = rec['fields']

failures, passed = [], 0
structs = {}
with tempfile.TemporaryDirectory() as out:
    out = pathlib.Path(out)
    for kind, convert in (('msg', convert_msg_to_idl), ('srv', convert_srv_to_idl), ('action', convert_action_to_idl)):
        for f in sorted((msgs / kind).glob(f'*.{kind}')):
            try:
                idl = convert(msgs, 'perpetua_msgs', f.relative_to(msgs), out / kind)
                content = parse_idl_file(IdlLocator(out, idl.relative_to(out))).content
            except Exception as e:  # noqa: BLE001 - every failure is reported
                failures.append(f'{f.name}: rosidl rejects it: {type(e).__name__}: {e}')
                continue
            for element in content.elements:
                if isinstance(element, Message):
                    parts = [element]
                elif isinstance(element, Service):
                    parts = [element.request_message, element.response_message]
                elif isinstance(element, Action):
                    parts = [element.goal, element.result, element.feedback]
                else:
                    continue
                for m in parts:
                    name = '/'.join([*m.structure.namespaced_type.namespaces, m.structure.namespaced_type.name])
                    structs[name] = [member.name for member in m.structure.members]

for name, fields in structs.items():
    if name not in rust:
        failures.append(f'{name}: rosidl defines it; the Rust crate does not')
    elif rust[name] != fields:
        failures.append(f'{name}: rosidl members {fields}, Rust fields {rust[name]}')
    else:
        passed += 1
for name in rust:
    if name.startswith('perpetua_msgs/') and name not in structs:
        failures.append(f'{name}: the Rust crate defines it; rosidl does not')

for f in failures:
    print('FAIL', f)
print(f'{passed} passed, {len(failures)} failed')
sys.exit(1 if failures else 0)
