# A learner's request for demonstrations: where the next ones should start (issue 16).
# Latched on demonstration_requests; a demonstrator with follow_requests starts its next
# demonstrations at these cells and names request_id in each answer.
std_msgs/Header header
# The world the request is for (ObjectWorld.world_id, or the map world's id).
string world_id
# Names the request ("<world id>#<n>"); answers carry it in their request_id.
string request_id
# Demonstrations learned from when the request was made.
uint32 demonstrations
# Requested start cells, state index s = y * width + x, best first.
int32[] start_cells
# The same cells' centres in the map frame (header.frame_id).
geometry_msgs/Pose[] start_poses
# The policy's score of each start (higher = more to learn there).
float64[] scores
# The scoring policy ("visit", "start" or "random").
string policy
# The proficiency asked for; NaN = any.
float64 proficiency
