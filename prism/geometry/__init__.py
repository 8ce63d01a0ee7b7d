"""Geometry: point clouds → PRISM particles (topology, exact mass properties), rotations, rock shapes."""
from .polyhedron import (MassProperties, PointCloudReport, clean_point_cloud, facet_edges,
                         hull_topology, mass_properties, principal_frame, rounded_volume)
from .particle import DEFAULT_VERTEX_MASS_FRACTION, PrismParticle, build_particle, vertex_mass_weights
from .rocks import (box_points, boulder_points, cube_points, gravel_points, random_rock_points,
                    rotate_points, scale_to_mass, scale_to_sieve_diameter, sieve_diameter)
from . import rotation

__all__ = ["MassProperties", "PointCloudReport", "clean_point_cloud", "facet_edges", "hull_topology",
           "mass_properties", "principal_frame", "rounded_volume", "DEFAULT_VERTEX_MASS_FRACTION", "PrismParticle",
           "build_particle", "vertex_mass_weights", "box_points", "boulder_points", "cube_points",
           "gravel_points", "random_rock_points", "rotate_points", "scale_to_mass",
           "scale_to_sieve_diameter", "sieve_diameter", "rotation"]
from .wire_mesh import (WireNet, double_twisted_hexagonal_panel, gabion_basket, merge_nodes,
                        net_statistics, welded_square_panel)
from . import wire_mesh

__all__ += ["WireNet", "double_twisted_hexagonal_panel", "gabion_basket", "merge_nodes", "net_statistics",
            "welded_square_panel", "wire_mesh"]
