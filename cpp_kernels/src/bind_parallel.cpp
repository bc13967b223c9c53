// Bindings of fdem::parallel (fdem._kernels.parallel): thin wrappers, array checks only.
#include "bindings.hpp"
#include "fdem/parallel/communicator.hpp"

namespace fdem::bindings {

void bind_parallel(py::module_ m) {
  m.doc() = "the MPI communicator of a distributed run (docs/parallel.md)";
  py::class_<parallel::Communicator>(m, "Communicator")
      .def(py::init<>(), "one rank, no MPI")
      .def(py::init([](std::int64_t handle) { return parallel::Communicator::from_fortran(handle); }), py::arg("fortran_handle"),
           "from mpi4py: Communicator(comm.py2f())")
      .def_property_readonly("rank", &parallel::Communicator::rank)
      .def_property_readonly("size", &parallel::Communicator::size);
}

}  // namespace fdem::bindings
