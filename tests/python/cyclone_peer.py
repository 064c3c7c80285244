"""A Cyclone DDS participant acting as a ROS 2 tool would, on loopback
(CYCLONEDDS_URI set by the caller), with types generated from msgs/.

usage: cyclone_peer.py MSGS_DIR MODE SECONDS   (domain: ROS_DOMAIN_ID)
  listen: subscribes to /uav_0, /uav_1 and both reward topics; prints a
          JSON summary of what it decoded.
  clock:  publishes rosgraph_msgs/Clock on /clock, 0.5 s of sim time every
          0.1 s, and prints the stamps of the /uav_0/pose it received.
  services: calls /delete_model and /add_model with rmw_cyclonedds's
          request/reply convention (a {u64 guid, i64 sequence} header before
          the payload on rq/<name>Request, rr/<name>Reply) and prints each
          response.
  action: sends goals to the /uav_0/move action through its services and
          topics (rq|rr/uav_0/move/_action/send_goal|get_result with the
          same convention, rt/uav_0/move/_action/feedback and the
          transient-local status topic): one the server must reject, one
          it must carry out, one it cancels (cancel_goal, action_msgs's
          CancelGoal); prints replies, feedback, statuses and results.
  late_reader: writes one /delete_model request, and makes its reply
          reader SECONDS later; prints the reply it got, or null.
  readme: runs the `ros2 service call` and `ros2 action send_goal` lines
          of the README given as argv[4], as those commands would under
          rmw_cyclonedds: each YAML payload filled into its type (the
          other fields at their defaults), sent, and the reply (for a
          goal, the result too) printed.
  parameters: calls /physics/get_parameters with the rmw_cyclonedds
          convention for SECONDS, as `ros2 param get` under rmw_cyclonedds
          would; prints whether a matching reply came, and how many poses
          of the physics it saw afterwards.
"""

import json
import os
import sys
import time

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cyclone_types import Types  # noqa: E402

types = Types(sys.argv[1])
mode, seconds = sys.argv[2], float(sys.argv[3])
dp = DomainParticipant(int(os.environ.get('ROS_DOMAIN_ID', '0')))
reliable = Policy.Reliability.Reliable(duration(seconds=1))
latched = Qos(reliable, Policy.Durability.TransientLocal, Policy.History.KeepLast(1000))
stream = Qos(reliable, Policy.Durability.Volatile, Policy.History.KeepLast(100))


def reader(topic, typename, qos):
    return DataReader(dp, Topic(dp, 'rt' + topic, types.get(typename), qos=qos), qos=qos)


def wait_until(condition, total=20):
    """Whether `condition()` came true within `total` seconds."""
    end = time.time() + total
    while time.time() < end:
        if condition():
            return True
        time.sleep(0.01)
    return False


def stamp(h):
    return h.stamp.sec + h.stamp.nanosec * 1e-9


class Client:
    """A service client with rmw_cyclonedds's convention: requests on
    rq/<name>Request and replies on rr/<name>Reply, each with a {u64 client
    guid, i64 sequence number} header before the payload."""

    guid = 0x5EED_0000_0000_0001
    sequence = 0

    def __init__(self, name, srv):
        self.request_t = types.cyclone_service(f'{srv}_Request')
        reply_t = types.cyclone_service(f'{srv}_Response')
        self.writer = DataWriter(dp, Topic(dp, f'rq{name}Request', self.request_t, qos=stream), qos=stream)
        self.reader = DataReader(dp, Topic(dp, f'rr{name}Reply', reply_t, qos=stream), qos=stream)

    def wait_for_service(self, total=20):
        """As rclpy's `wait_for_service`: until this client's request writer
        and reply reader have matched the server's endpoints (a request
        written before is lost), at most `total` seconds."""
        return wait_until(lambda: self.writer.get_publication_matched_status().current_count > 0
                          and self.reader.get_subscription_matched_status().current_count > 0, total)

    def call(self, total, each, poll=lambda: None, **fields):
        """The reply to a request sent every `each` seconds for at most
        `total` (the first may be lost before the server has matched), or
        None; `poll` runs while waiting."""
        end = time.time() + total
        while time.time() < end:
            Client.sequence += 1
            self.writer.write(self.request_t(client_guid=self.guid, sequence=Client.sequence, **fields))
            wait = min(end, time.time() + each)
            while time.time() < wait:
                poll()
                for rep in self.reader.take(N=10):
                    if rep.client_guid == self.guid and rep.sequence == Client.sequence:
                        return rep
                time.sleep(0.005)
        return None


if mode == 'listen':
    states = [reader(f'/uav_{u}', 'perpetua_msgs/msg/UavState', latched) for u in (0, 1)]
    rewards = [reader(f'/uav{u}_reward_collected', 'perpetua_msgs/msg/RewardCollected', latched) for u in (0, 1)]
    got = {'states': [[], []], 'rewards': [[], []]}
    end = time.time() + seconds
    while time.time() < end:
        for u in (0, 1):
            for s in states[u].take(N=100):
                got['states'][u].append({
                    'uav_id': s.uav_id, 't': stamp(s.header), 'waypoint': [s.waypoint.x, s.waypoint.y, s.waypoint.z],
                    'time_rewards': list(s.time_rewards), 'direction': s.direction, 'state_index': s.state_index,
                    'moving': s.moving,
                })
            for r in rewards[u].take(N=100):
                got['rewards'][u].append({'uav_id': r.uav_id, 't': stamp(r.header), 'bubble': r.bubble_name,
                                          'total': r.total, 'reward': r.reward})
        time.sleep(0.01)
    print(json.dumps(got))
elif mode == 'clock':
    clock_t = types.get('rosgraph_msgs/msg/Clock')
    time_t = types.get('builtin_interfaces/msg/Time')
    writer = DataWriter(dp, Topic(dp, 'rt/clock', clock_t, qos=stream), qos=stream)
    poses = reader('/uav_0/pose', 'geometry_msgs/msg/PoseStamped', stream)
    seen, t = [], 0.0
    end = time.time() + seconds
    while time.time() < end:
        t += 0.5
        writer.write(clock_t(clock=time_t(sec=int(t), nanosec=int(round((t % 1) * 1e9)))))
        time.sleep(0.1)
        seen.extend(stamp(p.header) for p in poses.take(N=1000))
    print(json.dumps({'published_up_to': t, 'pose_stamps': seen}))
elif mode == 'services':
    clients = {srv: Client(f'/{name}', f'perpetua_msgs/srv/{srv}')
               for srv, name in (('DeleteModel', 'delete_model'), ('AddModel', 'add_model'))}
    point_t = types.get('geometry_msgs/msg/Point')
    for c in clients.values():
        c.wait_for_service()

    def call(srv, retry, **fields):
        rep = clients[srv].call(20, 0.5, **fields) if retry else clients[srv].call(5, 5, **fields)
        return None if rep is None else {'success': rep.success, 'status_message': rep.status_message}

    out = [
        call('DeleteModel', True, name='bubble_9'),
        call('DeleteModel', False, name='bubble_2'),
        call('DeleteModel', False, name='bubble_2'),
        call('AddModel', False, name='bubble_2', has_position=True, position=point_t(x=0.0, y=0.0, z=0.0)),
        call('AddModel', False, name='bubble_2', has_position=True, position=point_t(x=-1.0, y=1.0, z=2.0)),
    ]
    print(json.dumps(out))
elif mode == 'action':
    base, action = '/uav_0/move/_action/', 'perpetua_msgs/action/Move'
    clients = {part: Client(base + part, 'action_msgs/srv/CancelGoal' if part == 'cancel_goal'
                            else f"{action}_{''.join(w.title() for w in part.split('_'))}")
               for part in ('send_goal', 'get_result', 'cancel_goal')}
    for c in clients.values():
        c.wait_for_service()
    feedback = reader(base + 'feedback', f'{action}_FeedbackMessage', stream)
    status = reader(base + 'status', 'action_msgs/msg/GoalStatusArray', latched)
    uuid_t, point_t, goal_t = (types.get(n) for n in (
        'unique_identifier_msgs/msg/UUID', 'geometry_msgs/msg/Point', f'{action}_Goal'))
    got = {'feedback': [], 'status': []}

    def uuid(k):
        return uuid_t(uuid=[k] * 16)

    def watch():
        for f in feedback.take(N=100):
            got['feedback'].append({'goal': f.goal_id.uuid[0], 'distance_left': f.feedback.distance_left,
                                    'position': [f.feedback.position.x, f.feedback.position.y,
                                                 f.feedback.position.z]})
        for a in status.take(N=100):
            got['status'].append([[st.goal_info.goal_id.uuid[0], st.status] for st in a.status_list])

    def call(part, retry, timeout, **fields):
        return clients[part].call(20, 0.5, watch, **fields) if retry else \
            clients[part].call(timeout, timeout, watch, **fields)

    # As a user would wait for `ros2 topic echo /uav_0 --once`: the server
    # publishes the state once the physics has reported a pose.
    state = reader('/uav_0', 'perpetua_msgs/msg/UavState', latched)
    end = time.time() + 20
    while time.time() < end and not state.take(N=1):
        time.sleep(0.01)
    # From way-point (-2, 1, 3), move_left leaves the grid: rejected. The
    # first call is retried until the server has matched the client.
    rep = call('send_goal', True, 5, goal_id=uuid(1),
               goal=goal_t(move='move_left', target=point_t(x=0.0, y=0.0, z=0.0)))
    got['rejected'] = None if rep is None else {'accepted': rep.accepted}
    rep = call('send_goal', False, 5, goal_id=uuid(2),
               goal=goal_t(move='', target=point_t(x=-2.0, y=0.0, z=3.0)))
    got['accepted'] = None if rep is None else {'accepted': rep.accepted,
                                                'stamp': rep.stamp.sec + rep.stamp.nanosec * 1e-9}
    # As a ROS 2 client does: ask for the result at once; the reply comes
    # when the move ends.
    rep = call('get_result', False, 30, goal_id=uuid(2))
    got['result'] = None if rep is None else {
        'status': rep.status, 'success': rep.result.success, 'message': rep.result.message,
        'waypoint': [rep.result.state.waypoint.x, rep.result.state.waypoint.y, rep.result.state.waypoint.z]}
    # A third goal, back to (-2, 1, 3), canceled: first by a cancel that
    # names another goal (nothing canceled), then by its own id.
    info_t, time_t = types.get('action_msgs/msg/GoalInfo'), types.get('builtin_interfaces/msg/Time')
    zero = time_t(sec=0, nanosec=0)
    call('send_goal', False, 5, goal_id=uuid(3), goal=goal_t(move='', target=point_t(x=-2.0, y=1.0, z=3.0)))
    got['cancels'] = []
    for k in (9, 3):
        rep = call('cancel_goal', False, 5, goal_info=info_t(goal_id=uuid(k), stamp=zero))
        got['cancels'].append(None if rep is None else {
            'return_code': rep.return_code, 'canceling': [g.goal_id.uuid[0] for g in rep.goals_canceling]})
    rep = call('get_result', False, 10, goal_id=uuid(3))
    got['canceled_result'] = None if rep is None else {'status': rep.status, 'message': rep.result.message}
    end = time.time() + 1
    while time.time() < end:
        watch()
        time.sleep(0.01)
    print(json.dumps(got))
elif mode == 'late_reader':
    # A client whose reply reader joins SECONDS after its request went out,
    # as a client whose endpoints the server discovers one by one: the
    # server must not answer before it has matched that reader.
    request_t = types.cyclone_service('perpetua_msgs/srv/DeleteModel_Request')
    reply_t = types.cyclone_service('perpetua_msgs/srv/DeleteModel_Response')
    writer = DataWriter(dp, Topic(dp, 'rq/delete_modelRequest', request_t, qos=stream), qos=stream)
    wait_until(lambda: writer.get_publication_matched_status().current_count > 0)
    writer.write(request_t(client_guid=Client.guid, sequence=1, name='bubble_9'))
    time.sleep(seconds)
    reader = DataReader(dp, Topic(dp, 'rr/delete_modelReply', reply_t, qos=stream), qos=stream)
    reply, end = None, time.time() + 5
    while reply is None and time.time() < end:
        reply = next((r.status_message for r in reader.take(N=10) if r.sequence == 1), None)
        time.sleep(0.005)
    print(json.dumps({'reply': reply}))
elif mode == 'parameters':
    client = Client('/physics/get_parameters', 'rcl_interfaces/srv/GetParameters')
    poses = reader('/uav_0/pose', 'geometry_msgs/msg/PoseStamped', stream)
    rep = client.call(seconds, 0.5, names=['real_time_factor'])
    poses.take(N=10000)
    time.sleep(1)
    print(json.dumps({'requests': Client.sequence, 'reply': None if rep is None else [v.double_value for v in rep.values],
                      'poses_after': len(poses.take(N=10000))}))
elif mode == 'readme':
    import re
    from ruamel.yaml import YAML
    command = re.compile(r'^ros2 (service call|action send_goal)( --feedback)? (\S+) (\S+) "(.*)"')
    lines = [m for m in (command.match(line) for line in open(sys.argv[4]).read().splitlines()) if m]
    state = reader('/uav_0', 'perpetua_msgs/msg/UavState', latched)
    end = time.time() + 20
    while time.time() < end and not state.take(N=1):
        time.sleep(0.01)
    clients, out = {}, []
    for m in lines:
        kind, name, typename, payload = m.group(1), m.group(3), m.group(4), YAML(typ='safe').load(m.group(5))
        if kind == 'service call':
            srv, base, first = typename, name, {'name': 'not_a_bubble'}
        else:
            srv, base, first = 'perpetua_msgs/action/Move_SendGoal', name + '/_action/send_goal', \
                {'goal': {'move': 'not_a_move'}}
        warm = [(base, srv, first)]
        if kind != 'service call':
            warm.append((name + '/_action/get_result', 'perpetua_msgs/action/Move_GetResult', {}))
        for b, t, harmless in warm:
            if b not in clients:
                # A harmless first request (an unknown bubble, a goal the
                # server rejects, the result of no goal), retried until
                # the server has matched.
                clients[b] = Client(b, t)
                request = types.build(f'{t}_Request', harmless)
                clients[b].call(20, 0.5, **{f: getattr(request, f) for f, _, _ in types.defs[f'{t}_Request']})
        if kind == 'service call':
            request = types.build(f'{srv}_Request', payload)
            fields = {f: getattr(request, f) for f, _, _ in types.defs[f'{srv}_Request']}
            rep = clients[base].call(5, 5, **fields)
            out.append({'line': m.group(0), 'ok': rep is not None and rep.success,
                        'reply': None if rep is None else rep.status_message})
            continue
        goal_id = types.get('unique_identifier_msgs/msg/UUID')(uuid=list(os.urandom(16)))
        goal = types.build(f'{typename}_Goal', payload)
        rep = clients[base].call(5, 5, goal_id=goal_id, goal=goal)
        if rep is None or not rep.accepted:
            out.append({'line': m.group(0), 'ok': False, 'reply': 'no reply' if rep is None else 'rejected'})
            continue
        rep = clients[name + '/_action/get_result'].call(30, 30, goal_id=goal_id)
        out.append({'line': m.group(0), 'ok': rep is not None and rep.status == 4,
                    'reply': None if rep is None else rep.result.message})
    print(json.dumps(out))
