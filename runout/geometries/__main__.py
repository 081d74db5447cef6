"""`python -m runout.geometries`: write the shipped meshes' STL files again."""

from . import write_all

for path in write_all():
    print(path)
