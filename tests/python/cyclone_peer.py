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


def stamp(h):
    return h.stamp.sec + h.stamp.nanosec * 1e-9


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
    guid = 0x5EED_0000_0000_0001
    calls = {}
    for srv in ('DeleteModel', 'AddModel'):
        base = 'delete_model' if srv == 'DeleteModel' else 'add_model'
        req_t = types.cyclone_service(f'perpetua_msgs/srv/{srv}_Request')
        rep_t = types.cyclone_service(f'perpetua_msgs/srv/{srv}_Response')
        w = DataWriter(dp, Topic(dp, f'rq/{base}Request', req_t, qos=stream), qos=stream)
        r = DataReader(dp, Topic(dp, f'rr/{base}Reply', rep_t, qos=stream), qos=stream)
        calls[srv] = (req_t, w, r)
    point_t = types.get('geometry_msgs/msg/Point')
    seq = 0

    def call(srv, retry, **fields):
        global seq
        req_t, w, r = calls[srv]
        end = time.time() + (20 if retry else 5)
        while time.time() < end:
            seq += 1
            w.write(req_t(client_guid=guid, sequence=seq, **fields))
            wait = time.time() + (0.5 if retry else 5)
            while time.time() < wait:
                for rep in r.take(N=10):
                    if rep.client_guid == guid and rep.sequence == seq:
                        return {'success': rep.success, 'status_message': rep.status_message}
                time.sleep(0.005)
        return None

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
    endpoints = {}
    for part in ('send_goal', 'get_result', 'cancel_goal'):
        camel = ''.join(w.title() for w in part.split('_'))
        srv = 'action_msgs/srv/CancelGoal' if part == 'cancel_goal' else f'{action}_{camel}'
        req_t = types.cyclone_service(f'{srv}_Request')
        rep_t = types.cyclone_service(f'{srv}_Response')
        w = DataWriter(dp, Topic(dp, f'rq{base}{part}Request', req_t, qos=stream), qos=stream)
        r = DataReader(dp, Topic(dp, f'rr{base}{part}Reply', rep_t, qos=stream), qos=stream)
        endpoints[part] = (req_t, w, r)
    feedback = reader(base + 'feedback', f'{action}_FeedbackMessage', stream)
    status = reader(base + 'status', 'action_msgs/msg/GoalStatusArray', latched)
    uuid_t, point_t, goal_t = (types.get(n) for n in (
        'unique_identifier_msgs/msg/UUID', 'geometry_msgs/msg/Point', f'{action}_Goal'))
    guid, seq = 0x5EED_0000_0000_0002, 0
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
        global seq
        req_t, w, r = endpoints[part]
        end = time.time() + (20 if retry else timeout)
        while time.time() < end:
            seq += 1
            w.write(req_t(client_guid=guid, sequence=seq, **fields))
            wait = time.time() + (0.5 if retry else timeout)
            while time.time() < wait:
                watch()
                for rep in r.take(N=10):
                    if rep.client_guid == guid and rep.sequence == seq:
                        return rep
                time.sleep(0.005)
        return None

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
elif mode == 'parameters':
    req_t = types.cyclone_service('rcl_interfaces/srv/GetParameters_Request')
    rep_t = types.cyclone_service('rcl_interfaces/srv/GetParameters_Response')
    w = DataWriter(dp, Topic(dp, 'rq/physics/get_parametersRequest', req_t, qos=stream), qos=stream)
    r = DataReader(dp, Topic(dp, 'rr/physics/get_parametersReply', rep_t, qos=stream), qos=stream)
    poses = reader('/uav_0/pose', 'geometry_msgs/msg/PoseStamped', stream)
    guid, seq, reply, samples = 0x5EED_0000_0000_0003, 0, None, 0
    end = time.time() + seconds
    while time.time() < end and reply is None:
        seq += 1
        w.write(req_t(client_guid=guid, sequence=seq, names=['real_time_factor']))
        wait = time.time() + 0.5
        while time.time() < wait and reply is None:
            for rep in r.take(N=10):
                samples += 1
                if rep.client_guid == guid and rep.sequence == seq:
                    reply = [v.double_value for v in rep.values]
            time.sleep(0.005)
    poses.take(N=10000)
    time.sleep(1)
    print(json.dumps({'requests': seq, 'reply': reply, 'reply_samples': samples,
                      'poses_after': len(poses.take(N=10000))}))
