# One demonstration: a state-action trajectory with its demonstrator's proficiency.
std_msgs/Header header
string demonstrator_id
# World this demonstration was sampled in (ObjectWorld.world_id).
string world_id
# Running index of this demonstration for its demonstrator.
uint64 sequence
# +1 expert, -1 optimising the inverted reward, 0 random; any value in [-1, 1].
float64 proficiency
# State index s = y * width + x, and action index (0 stay, 1 y+1, 2 x+1, 3 y-1, 4 x-1).
int32[] states
int32[] actions
# The DemonstrationRequest.request_id this demonstration answers ("" = none).
string request_id
