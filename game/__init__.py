"""Runnable scenes built on the engine (the city demo)."""
