# One decision of a UAV controller (topic /uav_N/telemetry).

string ALGORITHM_Q=q
string ALGORITHM_Q_HTN=q_htn
string ALGORITHM_RANDOM=random
string ALGORITHM_HTN_ONLY=htn_only

string SOURCE_RANDOM=random
string SOURCE_OPTIMAL=optimal
string SOURCE_PLANNER=planner

# stamp: simulated time of the decision.
std_msgs/Header header
uint32 uav_id
# ALGORITHM_*
string algorithm
# The exploration factor in force.
float64 eps
# The move chosen: a MOVE_* of perpetua_msgs/action/Move.
string action
# Where it came from: SOURCE_*.
string source
# The planner was asked and found no plan (the optimal action was taken).
bool no_plan
# The state the decision was made in (its dense index).
uint64 state_index
# The last finished move's reward.
uint32 reward
# R = sum over finished moves k of reward_discount^k r_k.
float64 cumulative_reward
# Undiscounted sum of the finished moves' rewards.
uint32 pops
# Entries in the state dictionary.
uint32 states_visited
# Decisions made so far, this one included.
uint64 decisions
