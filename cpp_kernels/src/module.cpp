// fdem._kernels: the C++ kernels, one submodule per layer of include/fdem/ (core, parallel,
// bulk, cohesive, contact, loads, membrane, solver), each bound in its own bind_<layer>.cpp.
#include <omp.h>

#include "bindings.hpp"

PYBIND11_MODULE(_kernels, m) {
  namespace fb = fdem::bindings;
  m.doc() = "fdem C++ kernels: bulk finite-strain tetrahedra, cohesive elements, contact and the explicit loop";
  m.def("set_num_threads", [](int n) { omp_set_num_threads(n); });
  m.def("get_max_threads", []() { return omp_get_max_threads(); });
  fb::bind_core(m.def_submodule("core"));  // first: the base class of the terms
  fb::bind_parallel(m.def_submodule("parallel"));
  fb::bind_membrane(m.def_submodule("membrane"));  // after core: its terms derive from ForceTerm
  fb::bind_bulk(m.def_submodule("bulk"));
  fb::bind_cohesive(m.def_submodule("cohesive"));
  fb::bind_contact(m.def_submodule("contact"));
  fb::bind_loads(m.def_submodule("loads"));
  fb::bind_solver(m.def_submodule("solver"));
}
