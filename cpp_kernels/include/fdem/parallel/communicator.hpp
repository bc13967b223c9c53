// fdem::parallel::Communicator — every MPI call of a distributed run, in one place (the MPI
// communicator of the run: mpi4py's, handed over by its Fortran handle). A run whose
// communicator has one rank makes no MPI call at all.
// Determinism: sums over the ranks are exact (core::ExactSum: integers), maxima are exact, and
// gathers keep rank order: every rank gets the same bits, whatever the rank count. Doc:
// docs/parallel.md.
#pragma once
// the C API only (Open MPI's deprecated C++ bindings need their own library)
#ifndef OMPI_SKIP_MPICXX
#define OMPI_SKIP_MPICXX 1
#endif
#ifndef MPICH_SKIP_MPICXX
#define MPICH_SKIP_MPICXX 1
#endif
#include <mpi.h>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "fdem/core/exact_sum.hpp"

namespace fdem::parallel {

template <typename T>
MPI_Datatype mpi_type();
template <>
inline MPI_Datatype mpi_type<double>() { return MPI_DOUBLE; }
template <>
inline MPI_Datatype mpi_type<std::int32_t>() { return MPI_INT32_T; }
template <>
inline MPI_Datatype mpi_type<std::int64_t>() { return MPI_INT64_T; }
template <>
inline MPI_Datatype mpi_type<std::uint8_t>() { return MPI_UINT8_T; }

class Communicator {
 public:
  Communicator() = default;  // serial: one rank, no MPI
  explicit Communicator(MPI_Comm c) : comm_(c) {
    int init = 0;
    MPI_Initialized(&init);
    if (!init) throw std::invalid_argument("parallel: MPI is not initialised (import mpi4py first)");
    MPI_Comm_rank(comm_, &rank_);
    MPI_Comm_size(comm_, &size_);
  }
  /// From mpi4py: Communicator(comm.py2f()).
  static Communicator from_fortran(std::int64_t handle) { return Communicator(MPI_Comm_f2c(static_cast<MPI_Fint>(handle))); }

  int rank() const { return rank_; }
  int size() const { return size_; }
  bool serial() const { return size_ == 1; }

  /// Element-wise largest of v[0..n) over the ranks, in place (one reduction).
  void max(double* v, int n) const {
    if (serial() || n == 0) return;
    check(MPI_Allreduce(MPI_IN_PLACE, v, n, MPI_DOUBLE, MPI_MAX, comm_), "allreduce");
  }

  /// Element-wise exact sum of a[0..n) over the ranks (core::ExactSum: the same bits as one
  /// process adding all the terms, on every rank).
  /// One reduction (MPI_Allreduce with an integer-sum operation on the packed values): the
  /// message size does not grow with the number of ranks, and integer addition in any order
  /// gives every rank the same bits.
  void sum_exact(core::ExactSum* a, int n) const {
    if (serial() || n == 0) return;
    static MPI_Datatype type = MPI_DATATYPE_NULL;
    static MPI_Op op = MPI_OP_NULL;
    if (type == MPI_DATATYPE_NULL) {  // created once per process, freed by MPI_Finalize
      check(MPI_Type_contiguous(core::ExactSum::kBytes, MPI_BYTE, &type), "type_contiguous");
      check(MPI_Type_commit(&type), "type_commit");
      check(MPI_Op_create(&exact_sum_op, 1, &op), "op_create");
    }
    std::vector<unsigned char> buf(static_cast<std::size_t>(n) * core::ExactSum::kBytes);
    for (int i = 0; i < n; ++i) a[i].pack(&buf[static_cast<std::size_t>(i) * core::ExactSum::kBytes]);
    check(MPI_Allreduce(MPI_IN_PLACE, buf.data(), n, type, op, comm_), "allreduce");
    for (int i = 0; i < n; ++i) a[i] = core::ExactSum::unpack(&buf[static_cast<std::size_t>(i) * core::ExactSum::kBytes]);
  }

  /// Every rank's vector, concatenated in rank order; counts[r] = rank r's length.
  template <typename T>
  std::vector<T> allgatherv(const std::vector<T>& mine, std::vector<int>* counts = nullptr) const {
    if (serial()) {
      if (counts) counts->assign(1, static_cast<int>(mine.size()));
      return mine;
    }
    std::vector<int> n(static_cast<std::size_t>(size_)), off(static_cast<std::size_t>(size_), 0);
    const int m = static_cast<int>(mine.size());
    check(MPI_Allgather(&m, 1, MPI_INT, n.data(), 1, MPI_INT, comm_), "allgather");
    for (int r = 1; r < size_; ++r) off[static_cast<std::size_t>(r)] = off[static_cast<std::size_t>(r) - 1] + n[static_cast<std::size_t>(r) - 1];
    std::vector<T> all(static_cast<std::size_t>(off.back() + n.back()));
    check(MPI_Allgatherv(mine.data(), m, mpi_type<T>(), all.data(), n.data(), off.data(), mpi_type<T>(), comm_), "allgatherv");
    if (counts) *counts = n;
    return all;
  }

  /// Personalised exchange: out[r] goes to rank r; returns what every rank sent to this one.
  template <typename T>
  std::vector<std::vector<T>> alltoallv(const std::vector<std::vector<T>>& out) const {
    if (static_cast<int>(out.size()) != size_) throw std::invalid_argument("parallel: alltoallv needs one buffer per rank");
    if (serial()) return out;
    std::vector<int> ns(static_cast<std::size_t>(size_)), nr(static_cast<std::size_t>(size_)), os(static_cast<std::size_t>(size_), 0),
        orr(static_cast<std::size_t>(size_), 0);
    for (int r = 0; r < size_; ++r) ns[static_cast<std::size_t>(r)] = static_cast<int>(out[static_cast<std::size_t>(r)].size());
    check(MPI_Alltoall(ns.data(), 1, MPI_INT, nr.data(), 1, MPI_INT, comm_), "alltoall");
    std::vector<T> send, recv;
    for (int r = 0; r < size_; ++r) {
      os[static_cast<std::size_t>(r)] = static_cast<int>(send.size());
      send.insert(send.end(), out[static_cast<std::size_t>(r)].begin(), out[static_cast<std::size_t>(r)].end());
    }
    int total = 0;
    for (int r = 0; r < size_; ++r) {
      orr[static_cast<std::size_t>(r)] = total;
      total += nr[static_cast<std::size_t>(r)];
    }
    recv.resize(static_cast<std::size_t>(total));
    check(MPI_Alltoallv(send.data(), ns.data(), os.data(), mpi_type<T>(), recv.data(), nr.data(), orr.data(), mpi_type<T>(), comm_), "alltoallv");
    std::vector<std::vector<T>> in(static_cast<std::size_t>(size_));
    for (int r = 0; r < size_; ++r)
      in[static_cast<std::size_t>(r)].assign(recv.begin() + orr[static_cast<std::size_t>(r)], recv.begin() + orr[static_cast<std::size_t>(r)] + nr[static_cast<std::size_t>(r)]);
    return in;
  }

  /// Point-to-point exchange with the neighbours: send[k] to ranks[k], recv[k] (sized by the
  /// caller) from ranks[k]. Non-blocking, completed before return.
  void exchange(const std::vector<int>& ranks, const std::vector<std::vector<double>>& send, std::vector<std::vector<double>>& recv,
                int tag) const {
    if (ranks.empty()) return;
    std::vector<MPI_Request> req(2 * ranks.size());
    for (std::size_t k = 0; k < ranks.size(); ++k)
      check(MPI_Irecv(recv[k].data(), static_cast<int>(recv[k].size()), MPI_DOUBLE, ranks[k], tag, comm_, &req[2 * k]), "irecv");
    for (std::size_t k = 0; k < ranks.size(); ++k)
      check(MPI_Isend(send[k].data(), static_cast<int>(send[k].size()), MPI_DOUBLE, ranks[k], tag, comm_, &req[2 * k + 1]), "isend");
    check(MPI_Waitall(static_cast<int>(req.size()), req.data(), MPI_STATUSES_IGNORE), "waitall");
  }


 private:
  MPI_Comm comm_ = MPI_COMM_SELF;
  int rank_ = 0, size_ = 1;
  static void exact_sum_op(void* in, void* inout, int* len, MPI_Datatype*) {
    const auto* a = static_cast<const unsigned char*>(in);
    auto* b = static_cast<unsigned char*>(inout);
    for (int i = 0; i < *len; ++i) {
      core::ExactSum s = core::ExactSum::unpack(b + static_cast<std::size_t>(i) * core::ExactSum::kBytes);
      s.add(core::ExactSum::unpack(a + static_cast<std::size_t>(i) * core::ExactSum::kBytes));
      s.pack(b + static_cast<std::size_t>(i) * core::ExactSum::kBytes);
    }
  }
  static void check(int err, const char* what) {
    if (err != MPI_SUCCESS) throw std::runtime_error(std::string("parallel: MPI ") + what + " failed (error " + std::to_string(err) + ")");
  }
};

}  // namespace fdem::parallel
