"""gmctl.objects: the built-in objects of the paper, mesh loading and checks, surface points.

>>> from gmctl.objects import load_object, surface_points
>>> box = load_object("box")
>>> positions, normals = surface_points(box, 100, seed=0)
"""

from gmctl.objects.catalogue import builtin_mesh, builtin_names, catalogue
from gmctl.objects.load import MESH_EXTENSIONS, GraspObject, ObjectOrMesh, load_object, mesh_hash, object_mesh
from gmctl.objects.surface import surface_points

__all__ = ["GraspObject", "MESH_EXTENSIONS", "builtin_mesh", "builtin_names", "catalogue",
           "load_object", "mesh_hash", "ObjectOrMesh", "object_mesh", "surface_points"]
