"""Precomputed animated impostors: view layouts, baking, packing, the database."""
