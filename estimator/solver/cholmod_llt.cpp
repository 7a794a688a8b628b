#include "estimator/solver/cholmod_llt.hpp"

#include <cholmod.h>

#include <algorithm>
#include <vector>

namespace relazy::solver {

const char* to_string(SparseStatus s) {
  switch (s) {
    case SparseStatus::kOk:
      return "ok";
    case SparseStatus::kNotPositiveDefinite:
      return "not positive definite";
    case SparseStatus::kNoFactor:
      return "no factorisation";
    case SparseStatus::kSizeMismatch:
      return "size mismatch";
    case SparseStatus::kCholmodError:
      return "CHOLMOD error";
  }
  return "unknown";
}

struct CholmodLlt::Impl {
  cholmod_common common{};
  cholmod_factor* L = nullptr;
  cholmod_dense* X = nullptr;  // solve2 output and workspaces, reused across solves
  cholmod_dense* Y = nullptr;
  cholmod_dense* E = nullptr;
  std::vector<int> col_ptr;
  std::vector<int> row_idx;
  cholmod_sparse A{};  // header only: arrays point at col_ptr/row_idx and the caller's values
  cholmod_dense B{};

  Impl() {
    cholmod_start(&common);
    common.print = 0;  // errors are returned as values, never printed
    common.error_handler = nullptr;
    // LLᵀ also for simplicial factors: an LDLᵀ factorisation would accept indefinite matrices,
    // and a trust-region solver must learn that its damped system is not positive definite.
    common.final_ll = 1;
  }
  ~Impl() {
    free_factor();
    cholmod_finish(&common);
  }
  void free_factor() {
    if (L) cholmod_free_factor(&L, &common);
    if (X) cholmod_free_dense(&X, &common);
    if (Y) cholmod_free_dense(&Y, &common);
    if (E) cholmod_free_dense(&E, &common);
  }
};

CholmodLlt::CholmodLlt() : impl_(std::make_unique<Impl>()) {}
CholmodLlt::~CholmodLlt() = default;

int CholmodLlt::nonzeros() const {
  return impl_->col_ptr.empty() ? 0 : impl_->col_ptr.back();
}

bool CholmodLlt::supernodal() const {
  return impl_->L && impl_->L->is_super;
}

double CholmodLlt::factor_nonzeros() const {
  return impl_->common.lnz;
}

std::size_t CholmodLlt::memory_in_use() const {
  return impl_->common.memory_inuse;
}

SparseStatus CholmodLlt::set_pattern(int n, std::span<const int> col_ptr,
                                     std::span<const int> row_idx, bool* analysed) {
  if (analysed) *analysed = false;
  Impl& m = *impl_;
  if (n <= 0 || col_ptr.size() != static_cast<std::size_t>(n) + 1 || col_ptr[0] != 0 ||
      row_idx.size() != static_cast<std::size_t>(col_ptr[n])) {
    return SparseStatus::kSizeMismatch;
  }
  const bool same =
      n == n_ && m.L != nullptr &&
      std::equal(col_ptr.begin(), col_ptr.end(), m.col_ptr.begin(), m.col_ptr.end()) &&
      std::equal(row_idx.begin(), row_idx.end(), m.row_idx.begin(), m.row_idx.end());
  if (same) return SparseStatus::kOk;

  m.free_factor();
  factor_ok_ = false;
  n_ = 0;
  m.col_ptr.assign(col_ptr.begin(), col_ptr.end());
  m.row_idx.assign(row_idx.begin(), row_idx.end());
  m.A = cholmod_sparse{};
  m.A.nrow = static_cast<std::size_t>(n);
  m.A.ncol = static_cast<std::size_t>(n);
  m.A.nzmax = m.row_idx.size();
  m.A.p = m.col_ptr.data();
  m.A.i = m.row_idx.data();
  m.A.x = nullptr;  // analysis reads the pattern only
  m.A.stype = 1;    // symmetric, upper triangle stored
  m.A.itype = CHOLMOD_INT;
  m.A.xtype = CHOLMOD_PATTERN;
  m.A.dtype = CHOLMOD_DOUBLE;
  m.A.sorted = 1;
  m.A.packed = 1;

  m.L = cholmod_analyze(&m.A, &m.common);
  ++analysis_count_;
  if (!m.L || m.common.status < CHOLMOD_OK) {
    m.free_factor();
    return SparseStatus::kCholmodError;
  }
  n_ = n;
  if (analysed) *analysed = true;
  return SparseStatus::kOk;
}

SparseStatus CholmodLlt::factorize(std::span<const double> values) {
  Impl& m = *impl_;
  factor_ok_ = false;
  if (!m.L) return SparseStatus::kNoFactor;
  if (values.size() != m.row_idx.size()) return SparseStatus::kSizeMismatch;
  m.A.x = const_cast<double*>(values.data());  // CHOLMOD reads A, never writes it
  m.A.xtype = CHOLMOD_REAL;
  const int ok = cholmod_factorize(&m.A, m.L, &m.common);
  m.A.x = nullptr;
  m.A.xtype = CHOLMOD_PATTERN;
  ++factorization_count_;
  if (m.common.status == CHOLMOD_NOT_POSDEF) return SparseStatus::kNotPositiveDefinite;
  if (!ok || m.common.status < CHOLMOD_OK) return SparseStatus::kCholmodError;
  factor_ok_ = true;
  return SparseStatus::kOk;
}

SparseStatus CholmodLlt::solve(std::span<const double> b, std::span<double> x) {
  Impl& m = *impl_;
  if (!factor_ok_) return SparseStatus::kNoFactor;
  if (b.size() != static_cast<std::size_t>(n_) || x.size() != static_cast<std::size_t>(n_)) {
    return SparseStatus::kSizeMismatch;
  }
  m.B = cholmod_dense{};
  m.B.nrow = static_cast<std::size_t>(n_);
  m.B.ncol = 1;
  m.B.nzmax = static_cast<std::size_t>(n_);
  m.B.d = static_cast<std::size_t>(n_);
  m.B.x = const_cast<double*>(b.data());  // read only
  m.B.xtype = CHOLMOD_REAL;
  m.B.dtype = CHOLMOD_DOUBLE;
  const int ok =
      cholmod_solve2(CHOLMOD_A, m.L, &m.B, nullptr, &m.X, nullptr, &m.Y, &m.E, &m.common);
  if (!ok || !m.X || m.common.status < CHOLMOD_OK) return SparseStatus::kCholmodError;
  const double* xs = static_cast<const double*>(m.X->x);
  std::copy(xs, xs + n_, x.data());
  return SparseStatus::kOk;
}

}  // namespace relazy::solver
