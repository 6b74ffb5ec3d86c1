"""The runs the `lirl` commands launch: the embedded session, offline replay, the Table II sweep.

They sit above the nodes and the core and share their outputs (runs.outputs: summary JSON,
CSV, EVD rows; runs.plots: figures), so a session, a replay and a sweep write the same formats.
"""
