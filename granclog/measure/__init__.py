"""Measurements of a configuration: contact angles, the surface, the packing, the arch."""
