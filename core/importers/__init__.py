"""Buildings from files nobody modelled with the grammar: CityJSON, OBJ and PLY meshes."""
