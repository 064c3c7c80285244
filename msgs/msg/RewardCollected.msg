# A bubble popped by a UAV (topics /uav0_reward_collected,
# /uav1_reward_collected): one message per pop.

# stamp: the simulated time of the pop.
std_msgs/Header header
uint32 uav_id
string bubble_name
geometry_msgs/Point bubble_position
# The reward credited for this pop (1 in the thesis's world).
int32 reward
# This UAV's pops so far, this one included.
uint32 total
