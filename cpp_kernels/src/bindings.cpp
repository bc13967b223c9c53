// pybind11 bindings of fdem._kernels: thin wrappers only (array checks and conversions). All
// physics lives in the headers under cpp_kernels/include/fdem.
#include <omp.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "fdem/bulk_elements.hpp"
#include "fdem/cohesive_elements.hpp"
#include "fdem/cohesive_law.hpp"
#include "fdem/contact_driver.hpp"
#include "fdem/explicit_dynamics.hpp"
#include "fdem/strength_sampling.hpp"

namespace py = pybind11;
using namespace fdem;

template <typename T>
using carray = py::array_t<T, py::array::c_style | py::array::forcecast>;

namespace {

void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}

// A (rows, 3) NumPy view on a solver-owned buffer; `owner` keeps the solver alive.
py::array_t<double> view3(std::vector<double>& buf, py::handle owner) {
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

CohesiveElements make_cohesive(carray<std::int32_t> nodes, carray<double> X, double kn, double ks, double tan_phi_i,
                               double tan_phi_f, carray<double> ft, carray<double> c, carray<double> GIc,
                               carray<double> GIIc, cohesive::MixedMode law, double beta, double eta) {
  require(nodes.ndim() == 3 && nodes.shape(1) == 2, "cie nodes must be (n_cie, 2, 3 or 6)");
  require(X.ndim() == 2 && X.shape(1) == 3, "X must be (n_nodes, 3)");
  const py::ssize_t n = nodes.shape(0);
  for (auto* a : {&ft, &c, &GIc, &GIIc}) require(a->ndim() == 1 && a->shape(0) == n, "ft, c, GIc, GIIc need one value per CIE");
  CohesiveElements e;
  e.setup(nodes.data(), n, static_cast<int>(nodes.shape(2)), X.data(), X.shape(0));
  cohesive::Params p;
  p.kn = kn; p.ks = ks; p.tan_phi_i = tan_phi_i; p.tan_phi_f = tan_phi_f; p.beta = beta; p.eta = eta; p.law = law;
  e.set_material(p, ft.data(), c.data(), GIc.data(), GIIc.data());
  return e;
}

// Per-point values of the CIE states (a copy), shape (n_cie, nfn).
template <class Get>
py::array_t<double> point_values(const CohesiveElements& e, Get get) {
  py::array_t<double> out({py::ssize_t(e.n_cie), py::ssize_t(e.nfn)});
  double* o = out.mutable_data();
  for (std::size_t i = 0; i < e.state.size(); ++i) o[i] = get(e.state[i]);
  return out;
}

contact::ContactDriver make_contact(carray<double> X, carray<std::int32_t> cells, carray<std::int32_t> vertices,
                                    carray<std::int32_t> particle, carray<std::int32_t> ext_cells, carray<std::int32_t> ext_faces,
                                    carray<std::int32_t> cie_cells, double eps_p, double kt_ratio, double buffer, double mu_pp,
                                    double mu_platen, double mu_broken) {
  require(X.ndim() == 2 && X.shape(1) == 3, "X must be (n_nodes, 3)");
  require(cells.ndim() == 2 && (cells.shape(1) == 4 || cells.shape(1) == 10), "cells must be (n_cells, 4 or 10)");
  require(vertices.ndim() == 2 && vertices.shape(0) == cells.shape(0) && vertices.shape(1) == 4, "vertices must be (n_cells, 4)");
  require(particle.size() == cells.shape(0), "particle needs one value per cell");
  require(ext_cells.size() == ext_faces.size(), "ext_cells and ext_faces must have the same length");
  require(cie_cells.size() % 2 == 0 && (cie_cells.size() == 0 || (cie_cells.ndim() == 2 && cie_cells.shape(1) == 2)), "cie_cells must be (n_cie, 2)");
  contact::ContactParams p;
  p.eps_p = eps_p; p.kt_ratio = kt_ratio; p.buffer = buffer;
  p.mu.particle_particle = mu_pp; p.mu.particle_platen = mu_platen; p.mu.broken_interface = mu_broken;
  contact::ContactDriver d;
  d.setup(X.shape(0), X.data(), cells.data(), static_cast<int>(cells.shape(1)), cells.shape(0), vertices.data(), particle.data(),
          ext_cells.data(), ext_faces.data(), ext_cells.size(), cie_cells.data(), cie_cells.size() / 2, p);
  return d;
}

Eigen::Vector3d vec3(carray<double> a, const char* what) {
  require(a.size() == 3, std::string(what) + " must have 3 components");
  return Eigen::Vector3d(a.data()[0], a.data()[1], a.data()[2]);
}

py::array_t<double> copy3(const Eigen::Vector3d& v) {
  py::array_t<double> out(3);
  for (int i = 0; i < 3; ++i) out.mutable_data()[i] = v[i];
  return out;
}

BulkElements make_bulk(carray<std::int32_t> cells, carray<double> X, carray<double> dphi, carray<double> w) {
  require(cells.ndim() == 2, "cells must be (n_cells, nodes_per_cell)");
  require(X.ndim() == 2 && X.shape(1) == 3, "X must be (n_nodes, 3)");
  require(dphi.ndim() == 3 && dphi.shape(2) == 3 && dphi.shape(1) == cells.shape(1), "dphi must be (n_quadrature, nodes_per_cell, 3)");
  require(w.ndim() == 1 && w.shape(0) == dphi.shape(0), "weights must be (n_quadrature,)");
  BulkElements b;
  b.setup(cells.data(), cells.shape(0), static_cast<int>(cells.shape(1)), X.data(), X.shape(0), dphi.data(), w.data(), static_cast<int>(w.shape(0)));
  return b;
}

}  // namespace

PYBIND11_MODULE(_kernels, m) {
  m.doc() = "fdem C++ kernels: bulk finite-strain tetrahedra, cohesive elements, contact and the explicit loop";
  m.def("set_num_threads", [](int n) { omp_set_num_threads(n); });
  m.def("get_max_threads", []() { return omp_get_max_threads(); });

  py::enum_<hyperelastic::Law>(m, "Law")
      .value("NeoHookean", hyperelastic::Law::NeoHookean)
      .value("StVenantKirchhoff", hyperelastic::Law::StVenantKirchhoff);

  py::class_<BulkElements>(m, "BulkElements")
      .def(py::init(&make_bulk), py::arg("cells"), py::arg("X"), py::arg("dphi"), py::arg("weights"))
      .def("set_material", [](BulkElements& b, hyperelastic::Law law, carray<double> mu, carray<double> lam) {
            require(mu.size() == b.n_cells && lam.size() == b.n_cells, "mu and lambda need one value per cell");
            b.set_material(law, mu.data(), lam.data());
          })
      .def("set_viscosity", [](BulkElements& b, carray<double> eta) {
            require(eta.size() == b.n_cells || eta.size() == 0, "bulk viscosity needs one value per cell");
            b.set_viscosity(eta.data(), eta.size());
          })
      .def("internal_force", [](BulkElements& b, carray<double> x, std::optional<carray<double>> v) {
            require(x.size() == 3 * b.n_nodes, "x must be (n_nodes, 3)");
            py::array_t<double> f({py::ssize_t(b.n_nodes), py::ssize_t(3)});
            std::ptrdiff_t bad;
            {
              py::gil_scoped_release release;
              bad = b.internal_force(x.data(), v ? v->data() : nullptr, f.mutable_data());
            }
            require(bad < 0, "cell " + std::to_string(bad) + " is inverted (J <= 0)");
            return f;
          }, py::arg("x"), py::arg("v") = py::none())
      .def("strain_energy", [](BulkElements& b, carray<double> x) {
            require(x.size() == 3 * b.n_nodes, "x must be (n_nodes, 3)");
            py::gil_scoped_release release;
            return b.strain_energy(x.data());
          })
      .def("element_omega2", [](const BulkElements& b, carray<double> me) {
            require(me.size() == b.n_cells * b.nn, "element masses must be (n_cells, nodes_per_cell)");
            for (py::ssize_t i = 0; i < me.size(); ++i) require(me.data()[i] > 0.0, "element masses must be positive");
            return py::array_t<double>(py::cast(b.element_omega2(me.data())));
          })
      .def_property_readonly("volume", [](const BulkElements& b) { return py::array_t<double>(py::cast(b.volume)); })
      .def_property_readonly("n_cells", [](const BulkElements& b) { return b.n_cells; })
      .def_property_readonly("n_nodes", [](const BulkElements& b) { return b.n_nodes; })
      .def_property_readonly("nodes_unique", [](const BulkElements& b) { return b.nodes_unique; });

  py::enum_<cohesive::MixedMode>(m, "MixedMode")
      .value("PowerLaw", cohesive::MixedMode::PowerLaw)
      .value("BenzeggaghKenane", cohesive::MixedMode::BenzeggaghKenane);

  m.def("sample_lognormal", [](double mean, double cov, std::int64_t n, std::uint64_t seed) {
        require(n >= 0, "the number of draws must be >= 0");
        return py::array_t<double>(py::cast(sample_lognormal(mean, cov, static_cast<std::size_t>(n), seed)));
      }, py::arg("mean"), py::arg("cov"), py::arg("n"), py::arg("seed"),
      "n lognormal draws of the given mean and coefficient of variation (reproducible per seed)");
  m.def("cohesion_from_ft", [](carray<double> ft, double phi_i, double fc_over_ft) {
        py::array_t<double> out(ft.size());
        for (py::ssize_t i = 0; i < ft.size(); ++i) out.mutable_data()[i] = cohesive::cohesion_from_ft(ft.data()[i], phi_i, fc_over_ft);
        return out;
      }, py::arg("ft"), py::arg("phi_i"), py::arg("fc_over_ft"),
      "c = fc_over_ft ft (1 - sin phi_i) / (2 cos phi_i) per value (phi_i in radians)");

  py::class_<CohesiveElements>(m, "CohesiveElements")
      .def(py::init(&make_cohesive), py::arg("nodes"), py::arg("X"), py::arg("kn"), py::arg("ks"), py::arg("tan_phi_i"),
           py::arg("tan_phi_f"), py::arg("ft"), py::arg("c"), py::arg("GIc"), py::arg("GIIc"),
           py::arg("law") = cohesive::MixedMode::PowerLaw, py::arg("beta") = 1.0, py::arg("eta") = 1.0)
      .def("copy", [](const CohesiveElements& e) { return CohesiveElements(e); }, "an independent copy (same state)")
      .def("reset_state", &CohesiveElements::reset_state)
      .def("update", [](CohesiveElements& e, carray<double> x, double t) {
            require(x.size() == 3 * e.n_nodes, "x must be (n_nodes, 3)");
            std::ptrdiff_t bad;
            {
              py::gil_scoped_release release;
              bad = e.update(x.data(), t);
            }
            require(bad < 0, "cohesive element " + std::to_string(bad) + " collapsed (zero mid-surface area)");
          }, py::arg("x"), py::arg("t") = 0.0, "one cohesive update (advances the history) at positions x")
      .def("forces", [](const CohesiveElements& e) {
            py::array_t<double> f({py::ssize_t(e.n_nodes), py::ssize_t(3)});
            std::fill(f.mutable_data(), f.mutable_data() + f.size(), 0.0);
            e.add_forces(f.mutable_data());
            return f;
          }, "internal nodal forces of the last update, (n_nodes, 3)")
      .def("omega2_bound", [](const CohesiveElements& e, carray<double> mass) {
            require(mass.size() == e.n_nodes, "mass must have one value per node");
            for (py::ssize_t i = 0; i < mass.size(); ++i) require(mass.data()[i] > 0.0, "masses must be positive");
            return e.omega2_bound(mass.data());
          })
      .def("omega2_single_spring", [](const CohesiveElements& e, carray<double> mass) {
            require(mass.size() == e.n_nodes, "mass must have one value per node");
            for (py::ssize_t i = 0; i < mass.size(); ++i) require(mass.data()[i] > 0.0, "masses must be positive");
            return e.omega2_single_spring(mass.data());
          })
      .def_property_readonly("n_cie", [](const CohesiveElements& e) { return e.n_cie; })
      .def_property_readonly("n_nodes", [](const CohesiveElements& e) { return e.n_nodes; })
      .def_property_readonly("nfn", [](const CohesiveElements& e) { return e.nfn; })
      .def_property_readonly("kn", [](const CohesiveElements& e) { return e.shared.kn; })
      .def_property_readonly("ks", [](const CohesiveElements& e) { return e.shared.ks; })
      .def_property_readonly("n_broken", &CohesiveElements::n_broken)
      .def_property_readonly("broken_area", &CohesiveElements::broken_area)
      .def("stored_energy", &CohesiveElements::stored_energy)
      .def("fracture_dissipation", &CohesiveElements::fracture_dissipation)
      .def("friction_dissipation", &CohesiveElements::friction_dissipation)
      .def_property_readonly("nodes", [](py::object self) { auto& e = self.cast<CohesiveElements&>(); return view(e.nodes, {e.n_cie, 2, e.nfn}, self); },
                             "(n_cie, 2, nfn) node pairs: side A (0) and side B (1)")
      .def_property_readonly("broken", [](py::object self) { auto& e = self.cast<CohesiveElements&>(); return view(e.broken, {e.n_cie}, self); })
      .def_property_readonly("free_face", [](py::object self) { auto& e = self.cast<CohesiveElements&>(); return view(e.free_face, {e.n_cie, 2}, self); })
      .def_property_readonly("break_time", [](py::object self) { auto& e = self.cast<CohesiveElements&>(); return view(e.break_time, {e.n_cie}, self); })
      .def_property_readonly("psi", [](py::object self) { auto& e = self.cast<CohesiveElements&>(); return view(e.psi, {e.n_cie}, self); })
      .def_property_readonly("fracture_energy", [](py::object self) { auto& e = self.cast<CohesiveElements&>(); return view(e.fracture_energy, {e.n_cie}, self); })
      .def_property_readonly("friction_energy", [](py::object self) { auto& e = self.cast<CohesiveElements&>(); return view(e.friction_energy, {e.n_cie}, self); })
      .def_property_readonly("area", [](py::object self) { auto& e = self.cast<CohesiveElements&>(); return view(e.area, {e.n_cie}, self); })
      .def_property_readonly("weight", [](py::object self) { auto& e = self.cast<CohesiveElements&>(); return view(e.weight, {e.n_cie, e.nfn}, self); })
      .def_property_readonly("ft", [](py::object self) { auto& e = self.cast<CohesiveElements&>(); return view(e.ft, {e.n_cie}, self); })
      .def_property_readonly("damage", [](const CohesiveElements& e) { return point_values(e, [](const cohesive::State& s) { return s.D; }); })
      .def_property_readonly("critical_energy", [](const CohesiveElements& e) { return point_values(e, [](const cohesive::State& s) { return s.GC; }); },
                             "G_C frozen at initiation per point (0 before initiation) [J/m^2]")
      .def_property_readonly("mode_mix", [](const CohesiveElements& e) { return point_values(e, [](const cohesive::State& s) { return s.mode_mix; }); });

  py::class_<contact::ContactDriver>(m, "ContactDriver")
      .def(py::init(&make_contact), py::arg("X"), py::arg("cells"), py::arg("vertices"), py::arg("particle"), py::arg("ext_cells"),
           py::arg("ext_faces"), py::arg("cie_cells"), py::arg("eps_p"), py::arg("kt_ratio"), py::arg("buffer"),
           py::arg("mu_particle_particle"), py::arg("mu_particle_platen"), py::arg("mu_broken_interface"))
      .def("copy", [](const contact::ContactDriver& d) { return contact::ContactDriver(d); }, "an independent copy (same state)")
      .def("add_platen", [](contact::ContactDriver& d, carray<double> point, carray<double> normal, double k) {
            return d.add_platen(vec3(point, "point"), vec3(normal, "normal"), k);
          }, py::arg("point"), py::arg("normal"), py::arg("penalty"))
      .def("set_platen_path", [](contact::ContactDriver& d, std::size_t k, carray<double> t, carray<double> u, carray<double> v_after) {
            require(u.size() == 3 * t.size(), "one displacement (3 components) per time");
            d.set_platen_path(k, static_cast<std::size_t>(t.size()), t.data(), u.data(), vec3(v_after, "v_after"));
          }, py::arg("platen"), py::arg("times"), py::arg("displacements"), py::arg("v_after"))
      .def("update", [](contact::ContactDriver& d, carray<double> x, carray<double> v, double dt, double t) {
            require(x.size() == 3 * d.topo.n_nodes && v.size() == x.size(), "x and v must be (n_nodes, 3)");
            require(d.topo.n_cie == 0, "update() from Python is for runs without CIEs");
            py::gil_scoped_release release;
            d.update(x.data(), v.data(), dt, t, nullptr, 0);
          }, py::arg("x"), py::arg("v"), py::arg("dt"), py::arg("t"), "one contact update (advances friction) at positions x")
      .def("forces", [](const contact::ContactDriver& d) {
            py::array_t<double> f({py::ssize_t(d.topo.n_nodes), py::ssize_t(3)});
            std::fill(f.mutable_data(), f.mutable_data() + f.size(), 0.0);
            d.add_forces(f.mutable_data(), 1.0);
            return f;
          }, "contact forces on the nodes of the last update, (n_nodes, 3)")
      .def("omega2_bound", [](const contact::ContactDriver& d, carray<double> mass) {
            require(mass.size() == d.topo.n_nodes, "mass must have one value per node");
            return d.omega2_bound(mass.data());
          })
      .def_property_readonly("n_elements", [](const contact::ContactDriver& d) { return d.topo.n_elems; })
      .def_property_readonly("n_active", [](const contact::ContactDriver& d) { return d.topo.active.size(); })
      .def_property_readonly("n_platens", [](const contact::ContactDriver& d) { return d.platens.size(); })
      .def_property_readonly("eps_p", [](const contact::ContactDriver& d) { return d.params.eps_p; })
      .def_property_readonly("buffer", [](const contact::ContactDriver& d) { return d.params.buffer; })
      .def_property_readonly("mean_face_height", &contact::ContactDriver::mean_face_height)
      .def_property_readonly("min_face_height", &contact::ContactDriver::min_face_height)
      .def("penalty_energy", &contact::ContactDriver::penalty_energy)
      .def("spring_energy", &contact::ContactDriver::spring_energy)
      .def("stored_energy", &contact::ContactDriver::stored_energy)
      .def("friction_dissipation", &contact::ContactDriver::friction_dissipation)
      .def("platen_work", &contact::ContactDriver::platen_work)
      .def("pairs", [](const contact::ContactDriver& d) {
            py::array_t<std::int32_t> out({py::ssize_t(d.pairs().size()), py::ssize_t(2)});
            for (std::size_t k = 0; k < d.pairs().size(); ++k) { out.mutable_data()[2 * k] = d.pairs()[k].i; out.mutable_data()[2 * k + 1] = d.pairs()[k].j; }
            return out;
          }, "(n, 2) candidate pairs of contact elements (sub-tet 8c + k of cell c for 10-node cells)")
      .def_property_readonly("element_nodes", [](const contact::ContactDriver& d) {
            py::array_t<std::int32_t> out({py::ssize_t(d.topo.n_elems), py::ssize_t(4)});
            std::copy(d.topo.elem_nodes.begin(), d.topo.elem_nodes.end(), out.mutable_data());
            return out;
          }, "(n_elements, 4) node ids of the contact elements (a copy)")
      .def_property_readonly("active_elements", [](const contact::ContactDriver& d) {
            return py::array_t<std::int32_t>(py::ssize_t(d.topo.active.size()), d.topo.active.data());
          }, "ids of the contact elements that take part now (a copy)")
      .def("platen", [](const contact::ContactDriver& d, std::size_t k) {
            require(k < d.platens.size(), "no such platen");
            const contact::Platen& p = d.platens[k];
            py::dict out;
            out["point"] = copy3(p.point(p.u)); out["normal"] = copy3(p.normal); out["penalty"] = p.penalty;
            out["displacement"] = copy3(p.u); out["force"] = copy3(p.force); out["normal_force"] = p.normal_force; out["work"] = p.work;
            return out;
          }, "state of platen k at the last update: force = force of the platen on the particles [N]")
      .def("stats", [](const contact::ContactDriver& d) {
            const contact::ContactStats& s = d.stats;
            py::dict out;
            out["pairs"] = s.pairs; out["platen_pairs"] = s.platen_pairs; out["touching"] = s.touching;
            out["touching_platen"] = s.touching_platen; out["active"] = s.active; out["searches"] = s.searches;
            out["updates"] = s.updates; out["degenerate"] = s.degenerate; out["t_search"] = s.t_search;
            out["t_narrow"] = s.t_narrow; out["t_update"] = s.t_update;
            return out;
          });

  m.def("tet_pair_contact", [](carray<double> xa, carray<double> xb, double eps_p) {
        require(xa.size() == 12 && xb.size() == 12, "xa and xb must be (4, 3)");
        contact::Mat34 a, b;
        for (int k = 0; k < 4; ++k)
          for (int d = 0; d < 3; ++d) { a(d, k) = xa.data()[3 * k + d]; b(d, k) = xb.data()[3 * k + d]; }
        const contact::TetPairResult r = contact::tet_tet_contact(a, b, eps_p);
        py::dict out;
        out["energy"] = r.energy; out["overlap_volume"] = r.overlap_volume; out["force_b"] = copy3(r.force_b);
        out["in_contact"] = r.in_contact;
        return out;
      }, py::arg("xa"), py::arg("xb"), py::arg("eps_p"), "potential contact of two 4-node tets (rows = nodes): energy, overlap, force on b");

  py::class_<ExplicitSolver>(m, "ExplicitSolver")
      .def(py::init([](const BulkElements& b, carray<double> mass, carray<double> x0, std::optional<CohesiveElements> c) {
             require(mass.size() == b.n_nodes, "mass must have one value per node");
             require(x0.size() == 3 * b.n_nodes, "x0 must be (n_nodes, 3)");
             require(!b.mu.empty(), "set the material before creating the solver");
             if (c) require(c->n_nodes == b.n_nodes, "the cohesive elements were built for another node layout");
             return new ExplicitSolver(b, mass.data(), x0.data(), c ? *c : CohesiveElements{});
           }), py::arg("bulk"), py::arg("mass"), py::arg("x0"), py::arg("cohesive") = py::none())
      .def_property_readonly("cohesive", [](ExplicitSolver& s) -> CohesiveElements& { return s.cie; }, py::return_value_policy::reference_internal,
                             "the solver's own cohesive elements (live state)")
      .def("set_contact", [](ExplicitSolver& s, const contact::ContactDriver& c) { s.set_contact(c); },
           "install (a copy of) the contact; before initialise()")
      .def_property_readonly("contact", [](ExplicitSolver& s) -> contact::ContactDriver& { return s.contact; }, py::return_value_policy::reference_internal,
                             "the solver's own contact driver (live state)")
      .def_property_readonly("has_contact", &ExplicitSolver::has_contact)
      .def_property_readonly("x", [](py::object self) { return view3(self.cast<ExplicitSolver&>().x, self); })
      .def_property_readonly("v", [](ExplicitSolver& s) {  // full-step velocities (a copy)
            py::array_t<double> out({py::ssize_t(s.bulk.n_nodes), py::ssize_t(3)});
            const std::vector<double> v = s.velocity();
            std::copy(v.begin(), v.end(), out.mutable_data());
            return out;
          })
      .def_property_readonly("v_half", [](py::object self) { return view3(self.cast<ExplicitSolver&>().v_half, self); })
      .def_property_readonly("f_int", [](py::object self) { return view3(self.cast<ExplicitSolver&>().f_int, self); })
      .def_property_readonly("reaction", [](ExplicitSolver& s) { return py::array_t<double>(py::cast(s.reactions())); })
      .def("sync", &ExplicitSolver::sync, "evaluate f_int and the reactions at the current state")
      .def_property_readonly("mass", [](const ExplicitSolver& s) { return py::array_t<double>(py::cast(s.mass)); })
      .def_readwrite("dt", &ExplicitSolver::dt)
      .def_readwrite("mass_damping", &ExplicitSolver::mass_damping)
      .def_readonly("time", &ExplicitSolver::time)
      .def_readonly("steps_done", &ExplicitSolver::steps_done)
      .def("set_loads", [](ExplicitSolver& s, carray<double> f) {
            require(f.size() == s.n_dofs(), "loads must be (n_nodes, 3)");
            s.set_loads(f.data());
          })
      .def("set_prescribed", [](ExplicitSolver& s, carray<std::int64_t> dofs, carray<double> vel) {
            require(dofs.size() == vel.size(), "one velocity per prescribed dof");
            s.set_prescribed(dofs.data(), vel.data(), dofs.size());
          })
      .def("set_velocity", [](ExplicitSolver& s, carray<double> v) {
            require(v.size() == s.n_dofs(), "velocity must be (n_nodes, 3)");
            s.set_velocity(v.data());
          })
      .def("initialise", &ExplicitSolver::initialise)
      .def("advance", [](ExplicitSolver& s, std::int64_t n) {
            require(s.dt > 0.0 && std::isfinite(s.dt), "the time step must be positive");
            py::gil_scoped_release release;
            s.advance(n);
          })
      .def("energies", [](ExplicitSolver& s) {
            const EnergyTerms e = s.energies();
            py::dict d;
            d["W"] = e.work; d["Es"] = e.strain; d["Ek"] = e.kinetic; d["Edamp"] = e.damping; d["E0"] = e.initial;
            d["Ed"] = e.fracture; d["Ef"] = e.friction; d["Es_cie"] = e.strain_cie;
            d["Es_contact"] = e.strain_contact; d["Ef_contact"] = e.friction_contact; d["W_platens"] = e.work_platens;
            return d;
          });
}
