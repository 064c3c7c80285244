"""Cyclone DDS (Python cyclonedds) types generated from the .msg files
under msgs/ and msgs/rust/standard/ (and the wire types of each action,
derived from its .action file by rosidl's rule): Python source is generated as idlc
would write it, with ROS 2's DDS type names (pkg::msg::dds_::Name_), and
executed, so that a drift in a message breaks the tests.
"""

import pathlib
import re

PRIMITIVES = {
    'bool': 'bool', 'byte': 'types.uint8', 'char': 'types.uint8', 'uint8': 'types.uint8', 'int8': 'types.int8',
    'int16': 'types.int16', 'uint16': 'types.uint16', 'int32': 'types.int32', 'uint32': 'types.uint32',
    'int64': 'types.int64', 'uint64': 'types.uint64', 'float32': 'types.float32', 'float64': 'types.float64',
    'string': 'str',
}


def _fields(text, package):
    out = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        ty, rest = line.split(None, 1)
        if '=' in rest:
            continue  # a constant
        name = rest.split()[0]
        m = re.fullmatch(r'([\w/]+)(?:<=\d+)?(\[(<=)?(\d*)\])?', ty)
        base, arr, bounded, size = m.group(1), m.group(2), m.group(3), m.group(4)
        if base not in PRIMITIVES:
            base = 'std_msgs/Header' if base == 'Header' else (base if '/' in base else f'{package}/{base}')
            pkg, nm = base.split('/')
            base = f'{pkg}/msg/{nm}'
        out.append((name, base, None if not arr else ('seq' if (bounded or not size) else int(size))))
    return out


def _action_wire_types(action):
    """The types an action is carried in on the wire, derived from its
    goal, result and feedback as rosidl_parser's Action definition does:
    the send_goal and get_result services and the feedback message."""
    uuid, stamp = 'unique_identifier_msgs/msg/UUID', 'builtin_interfaces/msg/Time'
    return {
        f'{action}_SendGoal_Request': [('goal_id', uuid, None), ('goal', f'{action}_Goal', None)],
        f'{action}_SendGoal_Response': [('accepted', 'bool', None), ('stamp', stamp, None)],
        f'{action}_GetResult_Request': [('goal_id', uuid, None)],
        f'{action}_GetResult_Response': [('status', 'int8', None), ('result', f'{action}_Result', None)],
        f'{action}_FeedbackMessage': [('goal_id', uuid, None), ('feedback', f'{action}_Feedback', None)],
    }


def _py(name):
    return name.replace('/', '__')


class Types:
    """Types by ROS name ('pkg/msg/Name'), as cyclonedds classes."""

    def __init__(self, msgs_dir):
        msgs = pathlib.Path(msgs_dir)
        defs = {}
        for f in (msgs / 'msg').glob('*.msg'):
            defs[f'perpetua_msgs/msg/{f.stem}'] = _fields(f.read_text(), 'perpetua_msgs')
        for f in (msgs / 'rust' / 'standard').glob('*/msg/*.msg'):
            pkg = f.parent.parent.name
            defs[f'{pkg}/msg/{f.stem}'] = _fields(f.read_text(), pkg)
        packages = [(msgs, 'perpetua_msgs')] + [(d, d.name) for d in sorted((msgs / 'rust' / 'standard').iterdir())]
        for kind, parts in (('srv', ('Request', 'Response')), ('action', ('Goal', 'Result', 'Feedback'))):
            for pkg_dir, pkg in packages:
                for f in (pkg_dir / kind).glob(f'*.{kind}'):
                    for part, text in zip(parts, f.read_text().split('\n---\n'), strict=True):
                        defs[f'{pkg}/{kind}/{f.stem}_{part}'] = _fields(text, pkg)
        for f in (msgs / 'action').glob('*.action'):
            defs.update(_action_wire_types(f'perpetua_msgs/action/{f.stem}'))
        order, seen = [], set()

        def visit(n):
            if n in seen:
                return
            seen.add(n)
            for _, base, _ in defs[n]:
                if base not in PRIMITIVES:
                    visit(base)
            order.append(n)

        for n in sorted(defs):
            visit(n)
        src = ['from dataclasses import dataclass', 'from cyclonedds.idl import IdlStruct',
               'from cyclonedds.idl import types', '']
        for n in order:
            pkg, kind, short = n.split('/')
            # rmw_cyclonedds puts {u64 client guid, i64 sequence number} in
            # front of every request and reply: a second class per service
            # part (the action's send_goal and get_result included).
            variants = [(_py(n), [])]
            if kind == 'srv' or short.endswith(('_Request', '_Response')):
                variants.append((_py(n) + '__cyclone', [('client_guid', 'types.uint64'), ('sequence', 'types.int64')]))
            for cls_name, prefix in variants:
                self._emit(src, cls_name, f'{pkg}::{kind}::dds_::{short}_', prefix, defs[n])
        self.defs = defs
        self.source = '\n'.join(src)
        self.namespace = {'__name__': 'perpetua_cyclone_types'}
        exec(compile(self.source, 'perpetua_cyclone_types', 'exec'), self.namespace)  # noqa: S102 - our own generated code

    @staticmethod
    def _emit(src, cls_name, typename, prefix, fields):
        src.append('@dataclass')
        src.append(f'class {cls_name}(IdlStruct, typename="{typename}"):')
        for field, ty in prefix:
            src.append(f'    {field}: {ty}')
        if not fields and not prefix:
            src.append('    structure_needs_at_least_one_member: types.uint8 = 0')
        for field, base, arr in fields:
            ty = PRIMITIVES.get(base) or _py(base)
            if arr == 'seq':
                ty = f'types.sequence[{ty}]'
            elif arr is not None:
                ty = f'types.array[{ty}, {arr}]'
            src.append(f'    {field}: {ty}')
        src.append('')

    def build(self, name, value=None, cyclone=False):
        """An instance of `name` from a dict of some of its fields (as
        `ros2 service call` or `ros2 action send_goal` reads its YAML),
        the other fields at their defaults; with `cyclone`, the request
        header class, its header left to the caller (zero here)."""
        value = dict(value or {})
        unknown = set(value) - {f for f, _, _ in self.defs[name]}
        if unknown:
            raise KeyError(f'{name} has no field {sorted(unknown)}')
        kwargs = {'client_guid': 0, 'sequence': 0} if cyclone else {}
        for field, base, arr in self.defs[name]:
            v = value.get(field)
            if arr == 'seq':
                kwargs[field] = [self._scalar(base, x) for x in (v or [])]
            elif arr is not None:
                kwargs[field] = [self._scalar(base, x) for x in (v or [None] * arr)]
            else:
                kwargs[field] = self._scalar(base, v)
        cls = self.cyclone_service(name) if cyclone else self.get(name)
        return cls(**kwargs)

    def _scalar(self, base, v):
        if base not in PRIMITIVES:
            return self.build(base, v)
        if base == 'string':
            return '' if v is None else str(v)
        if base == 'bool':
            return bool(v)
        if base.startswith('float'):
            return float(v or 0.0)
        return int(v or 0)

    def get(self, name):
        return self.namespace[_py(name)]

    def cyclone_service(self, name):
        """A srv part with rmw_cyclonedds's request header in front."""
        return self.namespace[_py(name) + '__cyclone']
