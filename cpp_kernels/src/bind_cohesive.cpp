// Bindings of fdem::cohesive (fdem._kernels.cohesive): thin wrappers, array checks only.
#include <memory>

#include "bindings.hpp"
#include "fdem/cohesive/elements.hpp"
#include "fdem/cohesive/law.hpp"
#include "fdem/cohesive/strength_sampling.hpp"

namespace fdem::bindings {

namespace {
std::shared_ptr<cohesive::Elements> make_cohesive(carray<std::int32_t> nodes, carray<double> X, const cohesive::Params& p,
                                                  carray<double> ft, carray<double> c, carray<double> GIc, carray<double> GIIc) {
  require(nodes.ndim() == 3 && nodes.shape(1) == 2, "cie nodes must be (n_cie, 2, 3 or 6)");
  require(X.ndim() == 2 && X.shape(1) == 3, "X must be (n_nodes, 3)");
  const py::ssize_t n = nodes.shape(0);
  for (auto* a : {&ft, &c, &GIc, &GIIc}) require(a->ndim() == 1 && a->shape(0) == n, "ft, c, GIc, GIIc need one value per CIE");
  auto e = std::make_shared<cohesive::Elements>();
  e->setup(nodes.data(), n, static_cast<int>(nodes.shape(2)), X.data(), X.shape(0));
  e->set_material(p, ft.data(), c.data(), GIc.data(), GIIc.data());
  return e;
}

template <class Get>
py::array_t<double> point_values(const cohesive::Elements& e, Get get) {
  py::array_t<double> out({py::ssize_t(e.n_cie), py::ssize_t(e.nfn)});
  double* o = out.mutable_data();
  for (std::size_t i = 0; i < e.state.size(); ++i) o[i] = get(e.state[i]);
  return out;
}

}  // namespace

void bind_cohesive(py::module_ m) {
  m.doc() = "cohesive interface elements (paper Sect. 2.3) and their point-wise law";
  py::enum_<cohesive::MixedMode>(m, "MixedMode")
      .value("PowerLaw", cohesive::MixedMode::PowerLaw)
      .value("BenzeggaghKenane", cohesive::MixedMode::BenzeggaghKenane);

  m.def("sample_lognormal", [](double mean, double cov, std::int64_t n, std::uint64_t seed) {
        require(n >= 0, "the number of draws must be >= 0");
        return py::array_t<double>(py::cast(cohesive::sample_lognormal(mean, cov, static_cast<std::size_t>(n), seed)));
      }, py::arg("mean"), py::arg("cov"), py::arg("n"), py::arg("seed"),
      "n lognormal draws of the given mean and coefficient of variation (reproducible per seed)");
  m.def("cohesion_from_ft", [](carray<double> ft, double phi_i, double fc_over_ft) {
        py::array_t<double> out(ft.size());
        for (py::ssize_t i = 0; i < ft.size(); ++i) out.mutable_data()[i] = cohesive::cohesion_from_ft(ft.data()[i], phi_i, fc_over_ft);
        return out;
      }, py::arg("ft"), py::arg("phi_i"), py::arg("fc_over_ft"),
      "c = fc_over_ft ft (1 - sin phi_i) / (2 cos phi_i) per value (phi_i in radians)");

  py::class_<cohesive::Params>(m, "Params", "shared parameters of the law (Eq. 2-12), set by field name; per-CIE ft, c, GIc, GIIc are arrays")
      .def(py::init<>())
      .def_readwrite("kn", &cohesive::Params::kn)
      .def_readwrite("ks", &cohesive::Params::ks)
      .def_readwrite("tan_phi_i", &cohesive::Params::tan_phi_i)
      .def_readwrite("tan_phi_f", &cohesive::Params::tan_phi_f)
      .def_readwrite("beta", &cohesive::Params::beta)
      .def_readwrite("eta", &cohesive::Params::eta)
      .def_readwrite("law", &cohesive::Params::law);

  py::class_<cohesive::Elements, core::ForceTerm, std::shared_ptr<cohesive::Elements>>(m, "Elements")
      .def(py::init(&make_cohesive), py::arg("nodes"), py::arg("X"), py::arg("params"), py::arg("ft"), py::arg("c"), py::arg("GIc"),
           py::arg("GIIc"))
      .def("copy", [](const cohesive::Elements& e) { return std::make_shared<cohesive::Elements>(e); }, "an independent copy (same state)")
      .def("reset_state", &cohesive::Elements::reset_state)
      .def("update", [](cohesive::Elements& e, carray<double> x, double t) {
            require(x.size() == 3 * e.n_nodes, "x must be (n_nodes, 3)");
            std::ptrdiff_t bad;
            {
              py::gil_scoped_release release;
              bad = e.update(x.data(), t);
            }
            require(bad < 0, "cohesive element " + std::to_string(bad) + " collapsed (zero mid-surface area)");
          }, py::arg("x"), py::arg("t") = 0.0, "one cohesive update (advances the history) at positions x")
      .def("forces", [](const cohesive::Elements& e) {
            py::array_t<double> f({py::ssize_t(e.n_nodes), py::ssize_t(3)});
            std::fill(f.mutable_data(), f.mutable_data() + f.size(), 0.0);
            e.add_forces(f.mutable_data());
            return f;
          }, "internal nodal forces of the last update, (n_nodes, 3)")
      .def("omega2_single_spring", [](const cohesive::Elements& e, carray<double> mass) {
            require(mass.size() == e.n_nodes, "mass must have one value per node");
            for (py::ssize_t i = 0; i < mass.size(); ++i) require(mass.data()[i] > 0.0, "masses must be positive");
            return e.omega2_single_spring(mass.data());
          })
      .def("pack_records", [](const cohesive::Elements& e, carray<std::int32_t> idx) {
            std::vector<std::uint8_t> out;
            e.pack_records(idx.data(), idx.size(), out);
            return py::bytes(reinterpret_cast<const char*>(out.data()), out.size());
          }, py::arg("cies"), "the state of these CIEs as fixed-size records (MPI migration, docs/parallel.md)")
      .def("unpack_records", [](cohesive::Elements& e, py::bytes b, carray<std::int32_t> idx) {
            const std::string v = b;
            e.unpack_records(reinterpret_cast<const std::uint8_t*>(v.data()), v.size(), idx.data(), idx.size());
          }, py::arg("records"), py::arg("cies"), "sets these CIEs' state from pack_records of the same kind of CIEs")
      .def_property_readonly("record_bytes", &cohesive::Elements::record_bytes)
      .def_property_readonly("n_cie", [](const cohesive::Elements& e) { return e.n_cie; })
      .def_property_readonly("n_nodes", [](const cohesive::Elements& e) { return e.n_nodes; })
      .def_property_readonly("nfn", [](const cohesive::Elements& e) { return e.nfn; })
      .def_property_readonly("kn", [](const cohesive::Elements& e) { return e.shared.kn; })
      .def_property_readonly("ks", [](const cohesive::Elements& e) { return e.shared.ks; })
      .def_property_readonly("n_broken", &cohesive::Elements::n_broken)
      .def_property_readonly("broken_area", &cohesive::Elements::broken_area)
      .def("stored_energy", &cohesive::Elements::stored_energy)
      .def("fracture_dissipation", &cohesive::Elements::fracture_dissipation)
      .def("friction_dissipation", &cohesive::Elements::friction_dissipation)
      .def_property_readonly("nodes", [](py::object self) { auto& e = self.cast<cohesive::Elements&>(); return view(e.nodes, {e.n_cie, 2, e.nfn}, self); },
                             "(n_cie, 2, nfn) node pairs: side A (0) and side B (1)")
      .def_property_readonly("broken", [](py::object self) { auto& e = self.cast<cohesive::Elements&>(); return view(e.broken, {e.n_cie}, self); })
      .def_property_readonly("free_face", [](py::object self) { auto& e = self.cast<cohesive::Elements&>(); return view(e.free_face, {e.n_cie, 2}, self); })
      .def_property_readonly("break_time", [](py::object self) { auto& e = self.cast<cohesive::Elements&>(); return view(e.break_time, {e.n_cie}, self); })
      .def_property_readonly("psi", [](py::object self) { auto& e = self.cast<cohesive::Elements&>(); return view(e.psi, {e.n_cie}, self); })
      .def_property_readonly("fracture_energy", [](py::object self) { auto& e = self.cast<cohesive::Elements&>(); return view(e.fracture_energy, {e.n_cie}, self); })
      .def_property_readonly("friction_energy", [](py::object self) { auto& e = self.cast<cohesive::Elements&>(); return view(e.friction_energy, {e.n_cie}, self); })
      .def_property_readonly("area", [](py::object self) { auto& e = self.cast<cohesive::Elements&>(); return view(e.area, {e.n_cie}, self); })
      .def_property_readonly("weight", [](py::object self) { auto& e = self.cast<cohesive::Elements&>(); return view(e.weight, {e.n_cie, e.nfn}, self); })
      .def_property_readonly("ft", [](py::object self) { auto& e = self.cast<cohesive::Elements&>(); return view(e.ft, {e.n_cie}, self); })
      .def_property_readonly("damage", [](const cohesive::Elements& e) { return point_values(e, [](const cohesive::State& s) { return s.D; }); })
      .def_property_readonly("critical_energy", [](const cohesive::Elements& e) { return point_values(e, [](const cohesive::State& s) { return s.GC; }); },
                             "G_C frozen at initiation per point (0 before initiation) [J/m^2]")
      .def_property_readonly("mode_mix", [](const cohesive::Elements& e) { return point_values(e, [](const cohesive::State& s) { return s.mode_mix; }); });

}

}  // namespace fdem::bindings
