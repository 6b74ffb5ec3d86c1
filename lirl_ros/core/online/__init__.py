"""The online learner: input rules, refits, requests, what a learner saves."""
