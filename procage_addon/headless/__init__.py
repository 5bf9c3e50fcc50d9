"""Headless use: the batch (age, render, export without the UI; ``procage_addon/batch.py`` is its entry) and the
render set-up it uses."""
