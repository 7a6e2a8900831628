"""Fitting ``learned``'s models (and ``extended``'s linear prior) to motions in the dataset format:
``otpviz fit``. Sits beside evaluation (it scores what it fits with the eval protocol); the engine
never imports it."""
