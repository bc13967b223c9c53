// Tests of the assembled estimate of omega_max^2, cpp_kernels/include/fdem/solver/stable_step.hpp:
// on a fixed-fixed chain of n equal masses and springs (a term with a stiffness operator, no bulk)
// the Lanczos value equals the analytic (4k/m) sin^2(n pi / (2 (n + 1))) from below within its
// residual; a term without an operator enters by its bound (Weyl); the result does not depend on
// the thread count.
#include "fdem/solver/stable_step.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace {

// Springs k between consecutive nodes along x and to the ground at both ends (x only).
class Chain : public fdem::core::ForceTerm {
 public:
  Chain(std::ptrdiff_t n, double k, bool with_operator) : n_(n), k_(k), op_(with_operator) {}
  const char* name() const override { return "chain"; }
  std::ptrdiff_t term_nodes() const override { return n_; }
  void compute(const fdem::core::StepState&) override {}
  fdem::core::GatherView forces() const override { return {}; }
  fdem::core::TermEnergy energy() const override { return {}; }
  double omega2_bound(const double* mass) const override { return 4.0 * k_ / mass[0]; }  // Gershgorin
  bool add_stiffness(const double* v, double* Kv) const override {
    if (!op_) return false;
    for (std::ptrdiff_t i = 0; i < n_; ++i) {
      const double left = i > 0 ? v[3 * (i - 1)] : 0.0, right = i + 1 < n_ ? v[3 * (i + 1)] : 0.0;
      Kv[3 * i] += k_ * (2.0 * v[3 * i] - left - right);
    }
    return true;
  }
  void save(fdem::core::Archive&) const override {}
  void load(fdem::core::Archive&) override {}

 private:
  std::ptrdiff_t n_;
  double k_;
  bool op_;
};

constexpr double kPi = 3.14159265358979323846;

TEST(StableStep, LanczosFindsTheHighestFrequencyOfASpringChain) {
  const std::ptrdiff_t n = 200;
  const double k = 3e6, m = 0.02;
  std::vector<fdem::bulk::Elements> blocks;  // no bulk: the chain alone
  std::vector<std::shared_ptr<fdem::core::ForceTerm>> terms{std::make_shared<Chain>(n, k, true)};
  const std::vector<double> mass(n, m), x(3 * n, 0.0);
  const fdem::solver::FrequencyEstimate e = fdem::solver::highest_frequency(blocks, terms, mass, x, 300, 1e-3);
  const double s = std::sin(n * kPi / (2.0 * (n + 1)));
  const double exact = 4.0 * k / m * s * s;
  std::printf("[ measured ] chain of %td: ritz / exact = %.6f, (ritz + residual) / exact = %.6f, %d steps\n", n, e.ritz / exact,
              (e.ritz + e.residual) / exact, e.iterations);
  EXPECT_TRUE(e.converged);
  EXPECT_LE(e.ritz, exact * (1 + 1e-12));          // a Ritz value never exceeds lambda_max
  EXPECT_GE(e.ritz + e.residual, exact * (1 - 1e-12));  // and lambda_max lies within its residual
  EXPECT_LE(e.residual, 1e-3 * e.ritz);
  EXPECT_EQ(e.weyl, 0.0);
}

TEST(StableStep, ATermWithoutAnOperatorAddsItsBoundAndThreadsDoNotMatter) {
  const std::ptrdiff_t n = 50;
  const std::vector<double> mass(n, 1.0), x(3 * n, 0.0);
  std::vector<fdem::bulk::Elements> blocks;
  std::vector<std::shared_ptr<fdem::core::ForceTerm>> terms{std::make_shared<Chain>(n, 1.0, true), std::make_shared<Chain>(n, 2.0, false)};
  std::vector<fdem::solver::FrequencyEstimate> runs;
  for (int threads : {1, 2}) {
#ifdef _OPENMP
    omp_set_num_threads(threads);
#endif
    runs.push_back(fdem::solver::highest_frequency(blocks, terms, mass, x));
  }
  EXPECT_EQ(runs[0].weyl, 8.0);  // 4 k / m of the second chain
  EXPECT_EQ(runs[0].ritz, runs[1].ritz);
  EXPECT_EQ(runs[0].residual, runs[1].residual);
  EXPECT_EQ(runs[0].iterations, runs[1].iterations);
}

}  // namespace
