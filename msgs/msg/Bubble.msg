# A bubble of the registry (the thesis's sphere_dict entry) and its state.
string name
# Its registered place, metres.
geometry_msgs/Point position
# In the world now (false: popped, waiting to relapse).
bool available
# Simulated time of its last pop or delete_model; zero if it never popped.
builtin_interfaces/Time popped_at
