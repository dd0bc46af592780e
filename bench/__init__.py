"""The benchmark harness: CLI, episode loop, methods registry, performance probe."""
