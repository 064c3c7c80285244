# One UAV as the action server sees it (topics /uav_0, /uav_1): its measured
# position and the thesis's 7-field state S = (x, y, z, time_reward_1..M,
# direction), published when any field changes and at least at 10 Hz.

uint8 TIME_REWARD_RECENTLY_POPPED=0
uint8 TIME_REWARD_POPPED_A_WHILE_AGO=2
uint8 TIME_REWARD_AVAILABLE=3

uint8 DIRECTION_NONE=0
uint8 DIRECTION_NEGATIVE_X=1
uint8 DIRECTION_POSITIVE_X=2
uint8 DIRECTION_NEGATIVE_Y=3
uint8 DIRECTION_POSITIVE_Y=4

# stamp: simulated time; frame_id: the world frame ("map").
std_msgs/Header header
uint32 uav_id
# Measured position, metres (ENU).
geometry_msgs/Point position
# The way-point nearest the position: the state's x, y, z.
geometry_msgs/Point waypoint
# One per bubble of the registry, in its order: TIME_REWARD_*.
uint8[] time_rewards
# Where the nearest horizontally adjacent other UAV is: DIRECTION_*.
uint8 direction
# The state's dense index (the key of the state dictionary).
uint64 state_index
# Whether a move is being executed, and its target way-point.
bool moving
geometry_msgs/Point target
# Collision events (closer than the collision distance to another UAV) so far.
uint32 collisions
