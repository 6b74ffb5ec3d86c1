# What the learner knows and how its last fit went.
std_msgs/Header header
string world_id
string algorithm
uint32 demonstrations_total
# Distinct proficiencies seen and the number of demonstrations at each.
float64[] proficiencies
uint32[] demonstrations_per_proficiency
uint32 rejected_total
string last_rejection
uint32 refits
# EVD of the learned reward against the true one (hard and soft policy); NaN until known.
bool has_evd
float64 evd
float64 evd_soft
float64 fit_seconds
uint32 iterations
float64 objective
bool converged
# Free text: the last failure, or "ok".
string message
