"""Thin command-line entry points: compose the config, instantiate, run."""
