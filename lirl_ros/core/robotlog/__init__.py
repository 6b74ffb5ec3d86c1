"""A robot's own log: transforms through TF, pose streams, and the drives cut from them."""
