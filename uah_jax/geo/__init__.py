"""Real-world inputs and outputs: georeferenced terrain, GeoJSON zones, mission files."""
