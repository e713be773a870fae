"""``python -m engine.bake``: bake a character's impostor database (see __main__)."""
