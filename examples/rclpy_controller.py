"""A UAV controller of your own, in rclpy: it flies one UAV of a running
perpetua graph greedily, one way-point at a time, towards the nearest
bubble that is available, through the UAV's move action and state topic.

    python examples/rclpy_controller.py --uav 1 [--seconds 60]

Run it in place of `uav_controller_1` (docs/ros2.md
shows the commands); it prints one JSON line at the end: moves, rewards.
"""

import argparse
import json
import math
import time

import rclpy
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from perpetua_msgs.action import Move
from perpetua_msgs.msg import Bubbles, UavState

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
STEPS = {  # one grid step along each axis, as the move action names them
    (0, -1): "move_left", (0, 1): "move_right",
    (1, -1): "move_backward", (1, 1): "move_forward",
    (2, -1): "move_down", (2, 1): "move_up",
}


class GreedyController(Node):
    def __init__(self, uav: int):
        super().__init__(f"greedy_controller_{uav}")
        self.state = None
        self.bubbles = []
        self.create_subscription(UavState, f"/uav_{uav}", lambda m: setattr(self, "state", m), LATCHED)
        self.create_subscription(Bubbles, "/bubbles", lambda m: setattr(self, "bubbles", m.bubbles), LATCHED)
        self.move = ActionClient(self, Move, f"/uav_{uav}/move")
        self.moves = self.rewards = 0

    def next_move(self) -> str:
        """One step towards the nearest available bubble (the nearest of all
        while none is; another when the UAV is on it)."""
        here = [self.state.waypoint.x, self.state.waypoint.y, self.state.waypoint.z]
        places = [(b.available, [b.position.x, b.position.y, b.position.z]) for b in self.bubbles]
        others = [p for _, p in places if math.dist(p, here) > 0.5]
        available = [p for ok, p in places if ok and math.dist(p, here) > 0.5]
        goal = min(available or others, key=lambda p: math.dist(p, here))
        axis = max(range(3), key=lambda i: abs(goal[i] - here[i]))
        return STEPS[(axis, 1 if goal[axis] > here[axis] else -1)]

    def fly(self, seconds: float):
        if not self.move.wait_for_server(timeout_sec=30.0):
            raise SystemExit("no move action server in 30 s: is the action server running?")
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            rclpy.spin_once(self, timeout_sec=0.05)
            if self.state is None or not self.bubbles or self.state.moving:
                continue
            sent = self.move.send_goal_async(Move.Goal(move=self.next_move()))
            rclpy.spin_until_future_complete(self, sent, timeout_sec=10.0)
            handle = sent.result()
            if handle is None or not handle.accepted:
                continue  # the server logged why on /rosout; decide again
            result = handle.get_result_async()
            rclpy.spin_until_future_complete(self, result, timeout_sec=30.0)
            if result.done():
                self.moves += 1
                self.rewards += result.result().result.reward
                self.state = result.result().result.state


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--uav", type=int, default=1)
    parser.add_argument("--seconds", type=float, default=60.0, help="wall seconds to fly")
    args = parser.parse_args()
    rclpy.init()
    node = GreedyController(args.uav)
    try:
        node.fly(args.seconds)
        print(json.dumps({"uav": args.uav, "moves": node.moves, "rewards": node.rewards}))
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    main()
