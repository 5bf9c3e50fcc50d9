"""Stage-neutral geometry and array helpers shared by every stage: CSR rows, polygons, welding, hashing,
spatial hashes, symbol selection and triangulation. Imports numpy, the standard library and ``core.geom``
only."""
