# A complete objectworld problem: enough to rebuild the MDP, features and true reward exactly.
std_msgs/Header header
# Identifies this world; demonstrations and rewards name the world they belong to.
string world_id
uint32 width
uint32 height
uint8 n_colors
# Probability that the intended move happens; the rest is split over the other actions.
float64 determinism
float64 discount
int64 seed
# "binary" (distance indicators) or "continuous" (distances).
string feature_kind
ObjectPlacement[] objects
