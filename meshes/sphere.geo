// The paper's particle of the crushing test (Sect. 3): a sphere of 60 mm, 10-node tets at
// h = 10 mm (paper: 647 tets, ours 673). The same options as fdem.geometry.meshing.generate_sphere,
// so `mesh.shape = "file"`, `mesh.file = "meshes/sphere.geo"` gives the mesh of `fdem crush`.
// Units: m. Open it in gmsh to look at it, or mesh it: gmsh -3 meshes/sphere.geo
SetFactory("OpenCASCADE");
General.NumThreads = 1;
Mesh.Algorithm = 6;
Mesh.Algorithm3D = 1;
Mesh.MeshSizeMin = 0.01;
Mesh.MeshSizeMax = 0.01;
Mesh.MeshSizeFromCurvature = 0;
Mesh.ElementOrder = 2;
Sphere(1) = {0, 0, 0, 0.03};
Physical Volume(1) = {1};
