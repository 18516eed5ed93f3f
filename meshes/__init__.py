"""Tagged meshes for vansdem: generators (gmsh) and loading into DOLFINx."""

from .load import GmshSession, MeshError, TaggedMesh, from_gmsh_model, from_msh  # noqa: F401
