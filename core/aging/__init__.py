"""Aging application (thesis 4.3, 5.3.2): transfer, deepening, peeling, no_insert, debris."""
