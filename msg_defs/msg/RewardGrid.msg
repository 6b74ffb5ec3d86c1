# A reward over the grid, row-major (index y * width + x).
std_msgs/Header header
string world_id
# "true" for the simulator's reward, otherwise the algorithm that learned it.
string source
uint32 width
uint32 height
float32[] data
# GP predictive variance per state where the model has one; empty otherwise.
float32[] variance
# Demonstrations the reward was learned from (0 for the true reward).
uint32 n_demonstrations
# Where the grid lies: resolution (m per cell) and the pose of cell (0, 0)'s corner in
# header.frame_id, as nav_msgs/OccupancyGrid has it (objectworlds: 1 m cells from (0, 0)).
nav_msgs/MapMetaData info
