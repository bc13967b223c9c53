"""The gmsh scripts of meshes/: sphere.geo is the paper's crushing particle exactly as
generate_sphere meshes it (the default run's 673 ten-node tets, the same nodes), polyhedron.geo
a hull grain whose mesh has the octahedron's volume 4/3 abc; both read by read_msh."""
from pathlib import Path

import numpy as np
import pytest

from fdem.fem import dolfinx_backend as B
from fdem.geometry import meshing

MESHES = Path(__file__).resolve().parents[2] / "meshes"


def test_sphere_geo_is_the_default_crushing_mesh():
    a = meshing.read_msh(MESHES / "sphere.geo")
    b = meshing.generate_sphere(0.06, 0.01, 2)
    assert a.n_cells == b.n_cells == 673 and a.geometry_order == 2
    xa, xb = (np.sort(np.asarray(m.mesh.geometry.x), axis=0) for m in (a, b))
    assert np.array_equal(xa, xb)
    assert B.cell_volumes(a.mesh).sum() == pytest.approx(B.cell_volumes(b.mesh).sum(), rel=1e-14)


def test_polyhedron_geo_has_the_octahedrons_volume():
    p = meshing.read_msh(MESHES / "polyhedron.geo")
    assert p.n_particles == 1 and p.geometry_order == 1 and p.n_cells > 20
    assert B.cell_volumes(p.mesh).sum() == pytest.approx(4.0 / 3.0 * 0.010 * 0.008 * 0.006, rel=1e-12)
