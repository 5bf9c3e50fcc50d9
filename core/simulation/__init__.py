"""Per-frame simulation steps (thesis 4.2, 5.3.1): ruin_shield, rain_cast, cascade, corrode, collapse."""
