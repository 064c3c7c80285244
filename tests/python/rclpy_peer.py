"""ROS 2 Jazzy's own rclpy on rmw_fastrtps_cpp (PyPI wheels) as a peer of
perpetua's nodes: each mode does what a `ros2` command of the README does
(ros2cli is rclpy underneath) and prints what it saw as JSON for
tests/jazzy.rs to check.

    python rclpy_peer.py MODE SECONDS [ARG]

Every wait is for an event (a node seen, a sample, a reply) with SECONDS
as its limit; a limit reached is reported, not slept through.
"""

import json
import sys
import time

import rclpy
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


def to_plain(msg):
    """A message as JSON-able values."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {f: to_plain(getattr(msg, f)) for f in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)) or type(msg).__name__ == "array" or hasattr(msg, "tolist"):
        return [to_plain(v) for v in (msg.tolist() if hasattr(msg, "tolist") else msg)]
    if isinstance(msg, float) and msg != msg:
        return "nan"
    return msg


def spin_until(node, seconds, done):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if done():
            return True
        rclpy.spin_once(node, timeout_sec=0.05)
    return done()


def message_type(name):
    """perpetua_msgs/msg/UavState -> the Python class."""
    package, kind, cls = name.split("/")
    if kind == "action" and "_" in cls:
        # an action's topic types, e.g. Move_FeedbackMessage, as ros2 topic echo finds them
        action, part = cls.split("_", 1)
        module = __import__(f"{package}.{kind}", fromlist=[action])
        return getattr(getattr(module, action).Impl, part)
    module = __import__(f"{package}.{kind}", fromlist=[cls])
    return getattr(module, cls)


def graph(node, seconds, expected):
    """ros2 node list, ros2 node info NODE, ros2 topic list -t, ros2 action
    list: waits until every expected node shows its expected endpoints
    ({node: {"publishers": [...], "services": [...]}})."""
    from rclpy.action import get_action_server_names_and_types_by_node

    def view():
        nodes = {}
        for name, ns in node.get_node_names_and_namespaces():
            if name == node.get_name():
                continue
            try:
                nodes[name] = {
                    "namespace": ns,
                    "publishers": dict(node.get_publisher_names_and_types_by_node(name, ns)),
                    "subscriptions": dict(node.get_subscriber_names_and_types_by_node(name, ns)),
                    "services": dict(node.get_service_names_and_types_by_node(name, ns)),
                    "action_servers": dict(get_action_server_names_and_types_by_node(node, name, ns)),
                }
            except Exception as e:  # a node that went away between the calls
                nodes[name] = {"error": str(e)}
        return nodes

    def complete():
        nodes = view()
        for name, endpoints in expected.items():
            for kind, names in endpoints.items():
                seen = nodes.get(name, {}).get(kind, {})
                if not all(n in seen for n in names):
                    return False
        return True

    spin_until(node, seconds, complete)
    topics = dict(node.get_topic_names_and_types())
    # ros2 topic info -v TOPIC: which node each endpoint belongs to
    def type_hash(info):
        # As `ros2 topic info -v` prints it: RIHS01_<hex>, or INVALID.
        h = info.topic_type_hash
        version = getattr(h, "version", 0)
        return "INVALID" if version == 0 else f"RIHS{version:02d}_{bytes(h.value).hex()}"

    endpoints = {
        t: {
            "publishers": sorted(i.node_name for i in node.get_publishers_info_by_topic(t)),
            "subscriptions": sorted(i.node_name for i in node.get_subscriptions_info_by_topic(t)),
            "type_hashes": sorted(
                {(i.node_name, type_hash(i))
                 for i in node.get_publishers_info_by_topic(t) + node.get_subscriptions_info_by_topic(t)}
            ),
        }
        for t in topics
    }
    return {"nodes": view(), "topics": topics, "endpoints": endpoints}


def echo(node, seconds, topics):
    """ros2 topic echo TOPIC for each topic, with its documented QoS."""
    got = {}
    subs = []
    for t in topics:
        qos = QoSProfile(
            depth=t["depth"],
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if t["transient_local"] else DurabilityPolicy.VOLATILE,
        )

        def store(msg, name=t["name"]):
            got.setdefault(name, to_plain(msg))

        subs.append(node.create_subscription(message_type(t["type"]), t["name"], store, qos))
    spin_until(node, seconds, lambda: len(got) == len(topics))
    return got


def call(node, client, request, seconds):
    future = client.call_async(request)
    spin_until(node, seconds, future.done)
    return to_plain(future.result()) if future.done() else "no reply"


def services(node, seconds, _):
    """ros2 service call /delete_model and /add_model, good and bad."""
    from perpetua_msgs.srv import AddModel, DeleteModel

    delete = node.create_client(DeleteModel, "/delete_model")
    add = node.create_client(AddModel, "/add_model")
    for c in (delete, add):
        if not c.wait_for_service(timeout_sec=seconds):
            return {"error": f"{c.srv_name} not available"}
    calls = []

    def do(client, name, **fields):
        request = client.srv_type.Request()
        request.name = name
        for k, v in fields.items():
            setattr(request, k, v)
        calls.append({"service": client.srv_name, "name": name[:40], "response": call(node, client, request, seconds)})

    from geometry_msgs.msg import Point

    do(delete, "bubble_1")
    do(delete, "bubble_1")
    do(add, "bubble_1")
    do(delete, "no_such_bubble")
    do(add, "no_such_bubble")
    do(add, "bubble_2", has_position=True, position=Point(x=9.0, y=9.0, z=9.0))
    do(delete, "")
    return {"calls": calls}


def first_call(node, seconds, _):
    """A fresh client's first call: /delete_model of no bubble, timed from
    the call (the service already discovered) to its reply."""
    import time

    from perpetua_msgs.srv import DeleteModel

    client = node.create_client(DeleteModel, "/delete_model")
    if not client.wait_for_service(timeout_sec=seconds):
        return {"error": "/delete_model not available"}
    request = DeleteModel.Request()
    request.name = "no_such_bubble"
    start = time.monotonic()
    response = call(node, client, request, seconds)
    return {"seconds": time.monotonic() - start, "response": response}


def answers(node, seconds, arg):
    """After nodes were killed and restarted: does each node answer a
    fresh client's set_parameters, the action server a /delete_model, and
    is each topic heard? {"nodes": [...], "topics": [[name, type, depth,
    transient_local], ...]}; what answered, in how many seconds."""
    from rclpy.parameter_client import AsyncParameterClient
    from perpetua_msgs.srv import DeleteModel

    out = {"set_parameters": {}, "delete_model": None, "heard": {}}
    for target in arg["nodes"]:
        client = AsyncParameterClient(node, target)
        start = time.monotonic()
        if not client.wait_for_services(timeout_sec=seconds):
            out["set_parameters"][target] = "no service"
            continue
        future = client.set_parameters([Parameter("use_sim_time", value=False)])
        spin_until(node, seconds, future.done)
        out["set_parameters"][target] = (
            time.monotonic() - start if future.done() and future.result().results[0].successful else "no reply"
        )
    delete = node.create_client(DeleteModel, "/delete_model")
    start = time.monotonic()
    if delete.wait_for_service(timeout_sec=seconds):
        request = DeleteModel.Request()
        request.name = "no_such_bubble"
        reply = call(node, delete, request, seconds)
        out["delete_model"] = time.monotonic() - start if reply != "no reply" else "no reply"
    got = {}
    subs = []
    for name, type_name, depth, latched in arg["topics"]:
        qos = QoSProfile(
            depth=depth,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        subs.append(node.create_subscription(message_type(type_name), name, lambda m, n=name: got.setdefault(n, time.monotonic()), qos))
    start = time.monotonic()
    spin_until(node, seconds, lambda: len(got) == len(arg["topics"]))
    out["heard"] = {name: got[name] - start if name in got else "nothing" for name, *_ in arg["topics"]}
    return out


def action(node, seconds, name):
    """ros2 action send_goal --feedback /uav_0/move: a move with feedback
    and result, a goal canceled while it runs, a goal rejected."""
    from perpetua_msgs.action import Move

    client = ActionClient(node, Move, name)
    if not client.wait_for_server(timeout_sec=seconds):
        return {"error": f"{name} not available"}
    out = {}

    def run(move, cancel=False):
        feedback = []
        goal = Move.Goal(move=move)
        sent = client.send_goal_async(goal, feedback_callback=lambda f: feedback.append(to_plain(f.feedback)))
        spin_until(node, seconds, sent.done)
        handle = sent.result()
        if not handle.accepted:
            return {"accepted": False}
        entry = {"accepted": True}
        if cancel:
            spin_until(node, seconds, lambda: len(feedback) > 0)
            canceled = handle.cancel_goal_async()
            spin_until(node, seconds, canceled.done)
            entry["cancel"] = to_plain(canceled.result())
        result = handle.get_result_async()
        spin_until(node, seconds, result.done)
        r = result.result()
        entry.update(status=r.status, result=to_plain(r.result), feedback=len(feedback),
                     first_feedback=feedback[0] if feedback else None)
        return entry

    out["move"] = run("move_right")
    out["canceled"] = run("move_left", cancel=True)
    out["rejected"] = run("move_up")
    return out


def params(node, seconds, target):
    """ros2 param list / get / set / describe on a node."""
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, target)
    if not client.wait_for_services(timeout_sec=seconds):
        return {"error": f"{target}'s parameter services not available"}

    def wait(future):
        spin_until(node, seconds, future.done)
        return future.result()

    listed = wait(client.list_parameters())
    got = wait(client.get_parameters(["real_time_factor", "duration_s"]))
    set_ok = wait(client.set_parameters([Parameter("real_time_factor", value=3.0)]))
    set_bad = wait(client.set_parameters([Parameter("real_time_factor", value=-1.0)]))
    set_ro = wait(client.set_parameters([Parameter("duration_s", value=5.0)]))
    after = wait(client.get_parameters(["real_time_factor"]))
    described = wait(client.describe_parameters(["real_time_factor", "duration_s"]))
    return {
        "names": sorted(listed.result.names),
        "get": [to_plain(v) for v in got.values],
        "set": [to_plain(r) for r in set_ok.results + set_bad.results + set_ro.results],
        "after": to_plain(after.values[0]),
        "describe": [to_plain(d) for d in described.descriptors],
    }


def sim_time(node, seconds, _):
    """A node with use_sim_time follows the physics' /clock."""
    from rosgraph_msgs.msg import Clock

    node.set_parameters([Parameter("use_sim_time", value=True)])
    clocks = []
    node.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec + m.clock.nanosec * 1e-9), 10)
    spin_until(node, seconds, lambda: len(clocks) > 20 and node.get_clock().now().nanoseconds > 0)
    now = node.get_clock().now().nanoseconds * 1e-9
    return {"clock_type": str(node.get_clock().clock_type), "now": now, "latest_clock": max(clocks or [0.0]),
            "clocks": len(clocks)}


def clock_source(node, seconds, _):
    """An rclpy /clock that the physics follows (clock_source external)."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped
    from rosgraph_msgs.msg import Clock

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    clock = node.create_publisher(Clock, "/clock", qos)
    stamps = []
    node.create_subscription(
        PoseStamped, "/uav_0/pose", lambda m: stamps.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    reached = {}
    for target in (1.0, 2.5):
        def there():
            clock.publish(Clock(clock=Time(sec=int(target), nanosec=int(round((target % 1.0) * 1e9)))))
            return any(abs(s - target) < 1e-6 for s in stamps)
        deadline = time.monotonic() + seconds
        while not there() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        reached[str(target)] = max(stamps or [0.0])
    return {"reached": reached, "max_stamp": max(stamps or [0.0])}


def large(node, seconds, size):
    """Replies and samples of 100 kB: /bubbles whose names are long (the
    world file's), /delete_model asked for a name of `size` characters
    (its reply repeats it), then an ordinary request: its reply too."""
    from perpetua_msgs.msg import Bubbles
    from perpetua_msgs.srv import DeleteModel

    bubbles = []
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(Bubbles, "/bubbles", bubbles.append, qos)
    spin_until(node, seconds, lambda: len(bubbles) > 0)
    client = node.create_client(DeleteModel, "/delete_model")
    if not client.wait_for_service(timeout_sec=seconds):
        return {"error": "/delete_model not available"}
    replies = []
    for name in ("x" * int(size), "small"):
        reply = call(node, client, DeleteModel.Request(name=name), seconds)
        replies.append(len(reply["status_message"]) if isinstance(reply, dict) else reply)
    names = [len(b.name) for b in bubbles[0].bubbles] if bubbles else []
    return {"bubble_name_lengths": names, "reply_lengths": replies}


MODES = {"graph": graph, "echo": echo, "services": services, "action": action, "params": params,
         "sim_time": sim_time, "clock_source": clock_source, "large": large,
         "first_call": first_call, "answers": answers}


def main():
    mode, seconds = sys.argv[1], float(sys.argv[2])
    arg = sys.argv[3] if len(sys.argv) > 3 else None
    if arg and arg[0] in "[{":
        arg = json.loads(arg)
    rclpy.init()
    node = Node(f"rclpy_{mode}")
    try:
        print(json.dumps(MODES[mode](node, seconds, arg)))
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    main()
