"""Built-in systems; each is a plugin-ready esper processor with declared access."""
