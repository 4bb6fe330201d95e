"""Benchmarks: commands that print a table and write JSON (``swarmrt bench ...``), never timed tests."""
