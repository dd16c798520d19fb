"""tdem: discrete-element cracking of reinforced concrete (Voronoi beam lattice, elastic prediction)."""
__version__ = "0.1.0"
