# One drive of a demonstrator whose proficiency is known, as poses in the map frame.
std_msgs/Header header
string demonstrator_id
# Counts up per demonstrator; with demonstrator_id it names the drive.
uint32 sequence
# In [-1, 1]: 1 an expert, -1 optimises the inverted reward, 0 random behaviour.
float64 proficiency
# Poses in the map's frame (path.header.frame_id), in driving order.
nav_msgs/Path path
# The DemonstrationRequest.request_id this drive answers ("" = none).
string request_id
