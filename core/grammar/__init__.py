"""The CGA-style shape grammar (thesis 2.2, 5.2): mass modeling, component split, facade splits, insert."""
