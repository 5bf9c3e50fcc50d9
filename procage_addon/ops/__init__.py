"""The operators: buildings and their stacks (Add Building, Make Ageable, stack editing), the grammar tools on
selected faces and the grid, simulation and aging tools, the district bake of imported buildings, with the
building model cache they share."""
