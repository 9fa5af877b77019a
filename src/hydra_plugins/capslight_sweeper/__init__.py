"""Hydra plugin package of capslight (Hydra finds plugins in the ``hydra_plugins`` namespace only)."""
