// Bindings of fdem::core (fdem._kernels.core): the force-term protocol as seen from Python.
#include <memory>
#include <optional>

#include "bindings.hpp"
#include "fdem/core/term.hpp"

namespace fdem::bindings {

py::dict term_energy(const core::TermEnergy& e) {
  py::dict d;
  d["work"] = e.work;
  d["stored"] = e.stored;
  d["fracture"] = e.fracture;
  d["friction"] = e.friction;
  return d;
}

void bind_core(py::module_ m) {
  m.doc() = "the force-term protocol shared by the physics of the explicit loop (core/term.hpp)";
  py::class_<core::ForceTerm, std::shared_ptr<core::ForceTerm>>(m, "ForceTerm")
      .def_property_readonly("name", [](const core::ForceTerm& t) { return std::string(t.name()); })
      .def_property_readonly("term_nodes", &core::ForceTerm::term_nodes, "nodes of the layout the term was built on")
      .def("energy", [](const core::ForceTerm& t) { return term_energy(t.energy()); },
           "work (since the solver's initialise), stored, fracture and friction energy [J]")
      .def("omega2_bound", [](const core::ForceTerm& t, carray<double> mass) {
            require(mass.size() == t.term_nodes(), "mass must have one value per node");
            for (py::ssize_t i = 0; i < mass.size(); ++i) require(mass.data()[i] > 0.0, "masses must be positive");
            return t.omega2_bound(mass.data());
          }, py::arg("mass"), "upper bound of the squared highest frequency the term adds [1/s^2]")
      .def("stiffness_action", [](const core::ForceTerm& t, carray<double> v) -> py::object {
            require(v.size() == 3 * t.term_nodes(), "v must be (n_nodes, 3)");
            py::array_t<double> kv({py::ssize_t(t.term_nodes()), py::ssize_t(3)});
            std::fill(kv.mutable_data(), kv.mutable_data() + kv.size(), 0.0);
            if (!t.add_stiffness(v.data(), kv.mutable_data())) return py::none();
            return std::move(kv);
          }, py::arg("v"), "K v of the stiffness model behind omega2_bound, (n_nodes, 3); None if the term has none")
      .def("compute", [](core::ForceTerm& t, carray<double> x, std::optional<carray<double>> v, double time, double dt, std::int64_t step) {
            require(x.size() == 3 * t.term_nodes(), "x must be (n_nodes, 3)");
            if (v) require(v->size() == 3 * t.term_nodes(), "v must be (n_nodes, 3)");
            core::StepState st;
            st.x = x.data();
            st.v_half = v ? v->data() : nullptr;
            st.t = time;
            st.dt = dt;
            st.step = step;
            py::gil_scoped_release release;
            t.compute(st);
          }, py::arg("x"), py::arg("v") = py::none(), py::arg("t") = 0.0, py::arg("dt") = 0.0, py::arg("step") = 0,
          "the term's compute at positions x (and half-step velocities v) outside a solver (tests); collective where the term is")
      .def("node_forces", [](const core::ForceTerm& t) {
            const core::GatherView g = t.forces();
            py::array_t<double> f({py::ssize_t(t.term_nodes()), py::ssize_t(3)});
            std::fill(f.mutable_data(), f.mutable_data() + f.size(), 0.0);
            g.table->add_forces(g.force, f.mutable_data(), g.scale);
            return f;
          }, "forces of the last compute acting on the nodes, (n_nodes, 3) [N]");
}

}  // namespace fdem::bindings
