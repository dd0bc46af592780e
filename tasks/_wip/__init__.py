"""Tasks in progress: not discovered by ``tasks`` (the package name starts with "_"), not tested.

``hang_tape.py`` is the state of the hang_tape scene + expert when session 1 ended (see docs/status.md);
move it to ``tasks/hang_tape.py`` once its 24-cell expert measurements and tests pass.
"""
