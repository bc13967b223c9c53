# Builds the C++ extension fdem._kernels (C++17, Eigen, pybind11, OpenMP, MPI). Metadata: pyproject.toml.
import glob
import subprocess

from pybind11.setup_helpers import Pybind11Extension, ParallelCompile, build_ext
from setuptools import setup



def mpi(flag: str) -> list[str]:
    """Open MPI's own compiler wrapper says where its headers and library are (Debian's mpicc)."""
    return subprocess.run(["mpicc", f"--showme:{flag}"], check=True, capture_output=True, text=True).stdout.split()


ext = Pybind11Extension(
    "fdem._kernels",
    sorted(glob.glob("cpp_kernels/src/*.cpp")),
    include_dirs=["cpp_kernels/include", "/usr/include/eigen3", *mpi("incdirs")],
    library_dirs=mpi("libdirs"),
    libraries=mpi("libs"),
    cxx_std=17,
    extra_compile_args=["-O3", "-fopenmp", "-DNDEBUG", "-fno-math-errno"],
    extra_link_args=["-fopenmp"],
)
ParallelCompile(default=2).install()  # the binding files compile in parallel
setup(ext_modules=[ext], cmdclass={"build_ext": build_ext})
