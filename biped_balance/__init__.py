"""Wiring above the cores: the command line and (later) the lockstep runner."""
