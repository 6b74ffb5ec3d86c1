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
# How the last good fit started: "warm" (continued from the fit before) or "cold" ("" before
# any); with select=held_out, the held-out demonstrations' NLL per step under it (NaN else).
string refit_start
float64 held_out_nll
# Free text: the last failure, or "ok".
string message
# With the LIRL option estimate_proficiency: each demonstrator's id, its given label (NaN when
# unlabelled), the estimate and its standard deviation (NaN where the objective has no
# curvature to give one); empty otherwise.
string[] demonstrator_ids
float64[] given_proficiencies
float64[] estimated_proficiencies
float64[] proficiency_std
