"""The timeline: the in-memory runs, the frame handler, what it writes into Blender, the aged-frame cache and the
bake of the frame cache."""
