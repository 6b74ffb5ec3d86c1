"""The one MDP/soft-Bellman engine: solvers, likelihood, planning, EVD, demonstrations."""
