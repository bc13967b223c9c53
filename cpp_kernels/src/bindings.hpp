// Shared helpers of the binding files: array checks and views. No physics here.
#pragma once
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>

#include <Eigen/Core>
#include <stdexcept>
#include <string>
#include <vector>

#include "fdem/core/term.hpp"

namespace fdem::bindings {

namespace py = pybind11;

template <typename T>
using carray = py::array_t<T, py::array::c_style | py::array::forcecast>;

inline void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}

// A (rows, 3) NumPy view on an object-owned buffer; `owner` keeps the object alive.
inline py::array_t<double> view3(std::vector<double>& buf, py::handle owner) {
  const py::ssize_t n = static_cast<py::ssize_t>(buf.size() / 3);
  return py::array_t<double>({n, py::ssize_t(3)}, {py::ssize_t(3 * sizeof(double)), py::ssize_t(sizeof(double))}, buf.data(), owner);
}

// A read-only NumPy view of `shape` on a vector owned by a C++ object; `owner` keeps it alive.
template <typename T>
py::array_t<T> view(std::vector<T>& buf, std::vector<py::ssize_t> shape, py::handle owner) {
  std::vector<py::ssize_t> strides(shape.size(), py::ssize_t(sizeof(T)));
  for (std::size_t i = shape.size(); i-- > 1;) strides[i - 1] = strides[i] * shape[i];
  py::array_t<T> a(shape, strides, buf.data(), owner);
  a.attr("flags").attr("writeable") = false;
  return a;
}

inline Eigen::Vector3d vec3(carray<double> a, const char* what) {
  require(a.size() == 3, std::string(what) + " must have 3 components");
  return Eigen::Vector3d(a.data()[0], a.data()[1], a.data()[2]);
}

inline py::array_t<double> copy3(const Eigen::Vector3d& v) {
  py::array_t<double> out(3);
  for (int i = 0; i < 3; ++i) out.mutable_data()[i] = v[i];
  return out;
}

void bind_core(py::module_ m);
void bind_parallel(py::module_ m);
void bind_bulk(py::module_ m);
void bind_cohesive(py::module_ m);
void bind_contact(py::module_ m);
void bind_loads(py::module_ m);
void bind_membrane(py::module_ m);
void bind_solver(py::module_ m);

py::dict term_energy(const core::TermEnergy& e);

}  // namespace fdem::bindings
