"""Stage-neutral geometry and array helpers shared by every stage: CSR rows, polygons, welding, hashing,
spatial hashes and symbol selection. Imports numpy, the standard library and ``core.geom`` only."""
