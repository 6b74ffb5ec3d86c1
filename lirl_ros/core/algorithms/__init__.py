"""The IRL algorithms, their registry, options and shared results."""
