// Bindings of fdem::solver (fdem._kernels.solver): thin wrappers, array checks only.
#include "bindings.hpp"
#include "fdem/solver/explicit_dynamics.hpp"
#include "fdem/solver/stable_step.hpp"

namespace fdem::bindings {

namespace {

}  // namespace

void bind_solver(py::module_ m) {
  m.doc() = "the explicit central-difference loop of Eq. (1) with energy accounting";
  py::class_<solver::ExplicitSolver>(m, "ExplicitSolver")
      .def(py::init([](std::vector<bulk::Elements> blocks, carray<double> mass, carray<double> x0) {
             require(!blocks.empty(), "the solver needs at least one bulk block");
             const std::ptrdiff_t n = blocks.front().n_nodes;
             require(mass.size() == n, "mass must have one value per node");
             require(x0.size() == 3 * n, "x0 must be (n_nodes, 3)");
             for (const auto& b : blocks) require(!b.mu.empty(), "set the material of every bulk block before creating the solver");
             return new solver::ExplicitSolver(std::move(blocks), mass.data(), x0.data());
           }), py::arg("blocks"), py::arg("mass"), py::arg("x0"), "the explicit loop on bulk blocks (copied) over n_nodes nodes")
      .def("add_term", &solver::ExplicitSolver::add_term, py::arg("term"),
           "install a force term (shared, live: the object keeps its state); before initialise(); terms compute in this order")
      .def_property_readonly("terms", [](const solver::ExplicitSolver& s) { return s.terms; })
      .def_property_readonly("term_seconds", [](const solver::ExplicitSolver& s) {
            py::dict d;  // wall time in each term's compute since construction [s], by name
            for (std::size_t k = 0; k < s.terms.size(); ++k)
              d[py::str(s.terms[k]->name())] = k < s.term_seconds.size() ? s.term_seconds[k] : 0.0;
            return d;
          }, "wall time spent in each term's compute [s], by term name (diagnostics: not part of the state)")
      .def("set_owned_nodes", [](solver::ExplicitSolver& s, carray<std::uint8_t> owned, bool book_shared) {
            require(owned.size() == s.n_nodes(), "owned must have one flag per node");
            s.set_owned_nodes(owned.data(), book_shared);
          }, py::arg("owned"), py::arg("book_shared"),
           "MPI ranks (docs/parallel.md): 0 another rank's node, 1 own, 2 shared (advanced by every rank, its energies booked where book_shared); before initialise()")
      .def("redistribute", [](solver::ExplicitSolver& s, std::vector<bulk::Elements> blocks, carray<std::uint8_t> owned, bool book_shared,
                              carray<double> x, carray<double> v, carray<double> xref, bool before_load) {
            require(owned.size() == s.n_nodes(), "owned must have one flag per node");
            require(x.size() == s.n_dofs() && v.size() == s.n_dofs() && xref.size() == s.n_dofs(), "x, v and xref must be (n_nodes, 3)");
            s.redistribute(std::move(blocks), owned.data(), book_shared, x.data(), v.data(), xref.data(), before_load);
          }, py::arg("blocks"), py::arg("owned"), py::arg("book_shared"), py::arg("x"), py::arg("v_half"), py::arg("x_ref_load"),
           py::arg("before_load") = false,
           "MPI migration (docs/parallel.md): this rank's bulk blocks and node flags now, every node's x_n, v_{n-1/2} and load reference; between steps only")
      .def("replace_term", &solver::ExplicitSolver::replace_term, py::arg("k"), py::arg("term"),
           "term k becomes `term` (this rank's share after a migration)")
      .def_property_readonly("x_ref_load", [](py::object self) { return view3(self.cast<solver::ExplicitSolver&>().load_reference(), self); },
                             "the reference positions of the constant loads' work, W = f . (x - x_ref)")
      .def_property_readonly("terms_current", &solver::ExplicitSolver::terms_computed,
                             "this step's terms have computed (a sync since the last step)")
      .def("set_term_weight", &solver::ExplicitSolver::set_term_weight, py::arg("term"), py::arg("weight"),
           "weight of term k's energies in energies() (0 on all ranks but one for a term every rank computes alike)")
      .def_property_readonly("fused", &solver::ExplicitSolver::fused, "every node in at most one bulk cell: one sweep per step")
      .def_property_readonly("n_nodes", &solver::ExplicitSolver::n_nodes)
      .def_property_readonly("x", [](py::object self) { return view3(self.cast<solver::ExplicitSolver&>().x, self); })
      .def_property_readonly("v", [](solver::ExplicitSolver& s) {  // full-step velocities (a copy)
            py::array_t<double> out({py::ssize_t(s.n_nodes()), py::ssize_t(3)});
            const std::vector<double> v = s.velocity();
            std::copy(v.begin(), v.end(), out.mutable_data());
            return out;
          })
      .def_property_readonly("v_half", [](py::object self) { return view3(self.cast<solver::ExplicitSolver&>().v_half, self); })
      .def_property_readonly("f_int", [](py::object self) { return view3(self.cast<solver::ExplicitSolver&>().f_int, self); })
      .def_property_readonly("reaction", [](solver::ExplicitSolver& s) { return py::array_t<double>(py::cast(s.reactions())); })
      .def("sync", &solver::ExplicitSolver::sync, "evaluate f_int and the reactions at the current state")
      .def_property_readonly("mass", [](const solver::ExplicitSolver& s) { return py::array_t<double>(py::cast(s.mass)); })
      .def_readwrite("dt", &solver::ExplicitSolver::dt)
      .def_readwrite("mass_damping", &solver::ExplicitSolver::mass_damping)
      .def_readonly("time", &solver::ExplicitSolver::time)
      .def_readonly("steps_done", &solver::ExplicitSolver::steps_done)
      .def("set_loads", [](solver::ExplicitSolver& s, carray<double> f) {
            require(f.size() == s.n_dofs(), "loads must be (n_nodes, 3)");
            s.set_loads(f.data());
          })
      .def("set_prescribed", [](solver::ExplicitSolver& s, carray<std::int64_t> dofs, carray<double> vel) {
            require(dofs.size() == vel.size(), "one velocity per prescribed dof");
            s.set_prescribed(dofs.data(), vel.data(), dofs.size());
          })
      .def("set_velocity", [](solver::ExplicitSolver& s, carray<double> v) {
            require(v.size() == s.n_dofs(), "velocity must be (n_nodes, 3)");
            s.set_velocity(v.data());
          })
      .def("highest_frequency", [](solver::ExplicitSolver& s, int max_iterations, double rel_tol, const parallel::Communicator* comm,
                                   std::optional<carray<std::uint8_t>> books, std::optional<carray<std::int32_t>> node_global, double extent) {
            require(max_iterations > 0, "max_iterations must be positive");
            require(rel_tol > 0.0, "rel_tol must be positive");
            solver::Distributed dist;
            const bool split = comm != nullptr;
            if (split) {
              require(books && node_global && books->size() == s.n_nodes() && node_global->size() == s.n_nodes(),
                      "on MPI ranks: books and node_global need one value per node");
              require(extent > 0.0, "on MPI ranks: the whole model's extent must be > 0");
              dist = {comm, books->data(), node_global->data(), extent};
            }
            const solver::FrequencyEstimate e =
                solver::highest_frequency(s.blocks, s.terms, s.mass, s.x, max_iterations, rel_tol, split ? &dist : nullptr);
            py::dict d;
            d["ritz"] = e.ritz; d["residual"] = e.residual; d["weyl"] = e.weyl; d["weyl_terms"] = e.weyl_terms;
            d["iterations"] = e.iterations; d["converged"] = e.converged;
            return d;
          }, py::arg("max_iterations") = 300, py::arg("rel_tol") = 1e-3, py::arg("comm") = nullptr, py::arg("books") = py::none(),
          py::arg("node_global") = py::none(), py::arg("extent") = 0.0,
          "omega_max^2 of the assembled M^-1 K at the current positions by Lanczos (solver/stable_step.hpp): "
          "ritz, residual, weyl (bounds of the terms without a stiffness model), iterations, converged; on MPI ranks "
          "that each hold some of the particles: comm, the nodes each rank books, their global numbers, the whole extent")
      .def("initialise", &solver::ExplicitSolver::initialise)
      .def("save", [](const solver::ExplicitSolver& s) {
            core::Archive a;
            s.save(a);
            return py::bytes(reinterpret_cast<const char*>(a.bytes.data()), a.bytes.size());
          }, "the state of the loop and of every term (a checkpoint), as bytes")
      .def("load", [](solver::ExplicitSolver& s, py::bytes b) {
            const std::string str = b;
            core::Archive a(std::vector<std::uint8_t>(str.begin(), str.end()));
            s.load(a);
          }, py::arg("state"), "restores a state written by save() on a solver built the same way")
      .def("advance", [](solver::ExplicitSolver& s, std::int64_t n) {
            require(s.dt > 0.0 && std::isfinite(s.dt), "the time step must be positive");
            py::gil_scoped_release release;
            s.advance(n);
          })
      .def("energies", [](solver::ExplicitSolver& s) {
            const solver::EnergyTerms e = s.energies();
            py::dict d;
            d["W"] = e.work; d["Es"] = e.strain; d["Ek"] = e.kinetic; d["Edamp"] = e.damping; d["E0"] = e.initial;
            d["Ed"] = e.fracture; d["Ef"] = e.friction;
            py::dict terms;  // per term, by name
            for (std::size_t k = 0; k < s.terms.size(); ++k) terms[py::str(s.terms[k]->name())] = term_energy(e.terms[k]);
            d["terms"] = terms;
            return d;
          });
}

}  // namespace fdem::bindings
