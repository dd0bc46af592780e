"""The task modules: one per task, each defining ``TASK`` (discovered by ``tasks._discover``)."""
