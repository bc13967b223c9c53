// Bindings of fdem::loads (fdem._kernels.loads): thin wrappers, array checks only.
#include <memory>

#include "bindings.hpp"
#include "fdem/loads/pressure.hpp"

namespace fdem::bindings {

void bind_loads(py::module_ m) {
  m.doc() = "loads that follow the geometry and book their work (the confining pressure)";
  py::class_<loads::FollowerPressure, core::ForceTerm, std::shared_ptr<loads::FollowerPressure>>(m, "FollowerPressure")
      .def(py::init([](carray<std::int32_t> tri, carray<double> X, double area_factor) {
             require(tri.ndim() == 2 && tri.shape(1) == 3, "triangles must be (n, 3) node ids");
             require(X.ndim() == 2 && X.shape(1) == 3, "X must be (n_nodes, 3)");
             auto p = std::make_shared<loads::FollowerPressure>();
             p->setup(tri.data(), tri.shape(0), X.data(), X.shape(0), area_factor);
             return p;
           }), py::arg("triangles"), py::arg("X"), py::arg("area_factor") = 1.0,
           "a follower pressure on the triangles (oriented: (x1-x0)x(x2-x0) points out of the loaded body)")
      .def("set_ramp", &loads::FollowerPressure::set_ramp, py::arg("t_start"), py::arg("p_from"), py::arg("p_to"), py::arg("ramp"),
           "p rises smoothly from p_from at t_start to p_to over ramp seconds, then stays [Pa, s]")
      .def("pressure", &loads::FollowerPressure::pressure, py::arg("t"))
      .def_property_readonly("current_pressure", &loads::FollowerPressure::current_pressure, "p at the last compute [Pa]")
      .def("volume", [](const loads::FollowerPressure& p, carray<double> x) {
            require(x.size() == 3 * p.n_nodes, "x must be (n_nodes, 3)");
            return p.volume(x.data());
          }, py::arg("x"), "volume enclosed by the surface at positions x (divergence theorem) [m^3]")
      .def("compute", [](loads::FollowerPressure& p, carray<double> x, double t) {
            require(x.size() == 3 * p.n_nodes, "x must be (n_nodes, 3)");
            core::StepState s;
            s.x = x.data();
            s.t = t;
            p.compute(s);
          }, py::arg("x"), py::arg("t"), "the forces at positions x and time t (books the work since the last compute)")
      .def_property_readonly("loaded_nodes", [](const loads::FollowerPressure& p) { return py::array_t<std::int32_t>(py::cast(p.loaded)); })
      .def_property_readonly("n_triangles", [](const loads::FollowerPressure& p) { return p.n_tri; });
}

}  // namespace fdem::bindings
