#include "estimator/solver/schur_complement.hpp"

#include <algorithm>

namespace relazy::solver {
namespace {

using Eigen::Dynamic;
using Eigen::Map;
using Eigen::Matrix;
using Eigen::Matrix3d;
using Eigen::OuterStride;

template <int R, int C>
using MapMat = Map<Matrix<double, R, C>>;
template <int R, int C>
using CMapMat = Map<const Matrix<double, R, C>>;

// S_block (n1 x n2) -= W1 (n1 x 3) * E2ᵀ (3 x n2); fixed-size kernel for the common 6-dim poses.
void subtract_outer(double* S, const double* W1, const double* E2, int n1, int n2) {
  if (n1 == 6 && n2 == 6) {
    MapMat<6, 6>(S).noalias() -= CMapMat<6, 3>(W1) * CMapMat<6, 3>(E2).transpose();
  } else {
    MapMat<Dynamic, Dynamic>(S, n1, n2).noalias() -=
        CMapMat<Dynamic, 3>(W1, n1, 3) * CMapMat<Dynamic, 3>(E2, n2, 3).transpose();
  }
}

}  // namespace

bool SchurComplementSolver::set_structure(std::span<const int> block_sizes,
                                          std::span<const std::uint8_t> eliminable,
                                          std::span<const BlockPair> pairs, bool* changed) {
  if (changed) *changed = false;
  const int nb = static_cast<int>(block_sizes.size());
  bool valid = eliminable.size() == block_sizes.size();
  for (int s : block_sizes) valid = valid && s > 0;
  for (const BlockPair& p : pairs) valid = valid && p.a >= 0 && p.b >= 0 && p.a < nb && p.b < nb;
  if (!valid) return false;

  scratch_.clear();
  for (const BlockPair& p : pairs) {
    if (p.a != p.b) scratch_.emplace_back(std::min(p.a, p.b), std::max(p.a, p.b));
  }
  std::sort(scratch_.begin(), scratch_.end());
  scratch_.erase(std::unique(scratch_.begin(), scratch_.end()), scratch_.end());
  if (!offset_.empty() && std::ranges::equal(block_sizes, sizes_in_) &&
      std::ranges::equal(eliminable, elim_in_) && scratch_ == pairs_in_) {
    return true;
  }
  if (changed) *changed = true;
  factor_ok_ = false;
  sizes_in_.assign(block_sizes.begin(), block_sizes.end());
  elim_in_.assign(eliminable.begin(), eliminable.end());
  pairs_in_ = scratch_;

  offset_.assign(nb + 1, 0);
  for (int i = 0; i < nb; ++i) offset_[i + 1] = offset_[i] + block_sizes[i];

  // Adjacency (CSR) of the block graph.
  std::vector<int> adj_begin(nb + 1, 0), adj;
  for (const auto& [a, b] : pairs_in_) ++adj_begin[a + 1], ++adj_begin[b + 1];
  for (int i = 0; i < nb; ++i) adj_begin[i + 1] += adj_begin[i];
  adj.resize(adj_begin[nb]);
  {
    std::vector<int> fill(adj_begin.begin(), adj_begin.end() - 1);
    for (const auto& [a, b] : pairs_in_) adj[fill[a]++] = b, adj[fill[b]++] = a;
  }

  // Greedy elimination: a candidate becomes a point unless a neighbour already is one.
  pt_of_.assign(nb, -1);
  cam_of_.assign(nb, -1);
  point_block_.clear();
  cam_block_.clear();
  for (int b = 0; b < nb; ++b) {
    if (!eliminable[b] || block_sizes[b] != 3) continue;
    bool independent = true;
    for (int k = adj_begin[b]; k < adj_begin[b + 1]; ++k)
      independent = independent && pt_of_[adj[k]] < 0;
    if (independent) {
      pt_of_[b] = static_cast<int>(point_block_.size());
      point_block_.push_back(b);
    }
  }
  std::vector<int> cam_sizes;
  for (int b = 0; b < nb; ++b) {
    if (pt_of_[b] >= 0) continue;
    cam_of_[b] = static_cast<int>(cam_block_.size());
    cam_block_.push_back(b);
    cam_sizes.push_back(block_sizes[b]);
  }

  // Observations per point (its neighbours are all cameras), and the reduced system's pattern.
  const int np = eliminated_blocks();
  std::vector<BlockPair> cam_pairs;
  for (const auto& [a, b] : pairs_in_) {
    if (cam_of_[a] >= 0 && cam_of_[b] >= 0) cam_pairs.push_back({cam_of_[a], cam_of_[b]});
  }
  obs_begin_.assign(np + 1, 0);
  obs_cam_.clear();
  obs_data_.clear();
  obs_transposed_.clear();
  int data = 0;
  for (int p = 0; p < np; ++p) {
    const int b = point_block_[p];
    const auto first = static_cast<std::ptrdiff_t>(obs_cam_.size());
    for (int k = adj_begin[b]; k < adj_begin[b + 1]; ++k) obs_cam_.push_back(cam_of_[adj[k]]);
    std::sort(obs_cam_.begin() + first, obs_cam_.end());
    for (std::size_t k = first; k < obs_cam_.size(); ++k) {
      const int c = obs_cam_[k];
      obs_data_.push_back(data);
      data += 3 * cam_sizes[c];
      obs_transposed_.push_back(b < cam_block_[c]);
      for (std::size_t k2 = first; k2 < k; ++k2) cam_pairs.push_back({obs_cam_[k2], c});
    }
    obs_begin_[p + 1] = static_cast<int>(obs_cam_.size());
  }
  hcc_.set_structure(cam_sizes, cam_pairs);
  s_.set_structure(cam_sizes, cam_pairs);
  pair_begin_.assign(np + 1, 0);
  pair_slot_.clear();
  for (int p = 0; p < np; ++p) {
    for (int k1 = obs_begin_[p]; k1 < obs_begin_[p + 1]; ++k1) {
      for (int k2 = k1; k2 < obs_begin_[p + 1]; ++k2) {
        pair_slot_.push_back(s_.slot(obs_cam_[k1], obs_cam_[k2]));
      }
    }
    pair_begin_[p + 1] = static_cast<int>(pair_slot_.size());
  }
  hpp_.assign(9 * np, 0.0);
  vinv_.assign(9 * np, 0.0);
  hcp_.assign(data, 0.0);
  e_.assign(data, 0.0);
  w_.assign(data, 0.0);

  const int ncd = reduced_dim();
  rc_.assign(ncd, 0.0);
  xc_.assign(ncd, 0.0);
  mx_.assign(ncd, 0.0);
  my_.assign(ncd, 0.0);
  unit_.assign(rows(), 0.0);
  column_.assign(rows(), 0.0);
  if (reduced_is_dense()) {
    s_dense_.setZero(ncd, ncd);
    dense_llt_.emplace(ncd);
  } else {
    s_dense_.resize(0, 0);
    if (sparse_llt_.set_pattern(ncd, s_.col_ptr(), s_.row_idx()) != SparseStatus::kOk) return false;
  }
  return true;
}

SchurBlockRef SchurComplementSolver::hessian_block(int a, int b) {
  if (a > b || a < 0 || b >= static_cast<int>(cam_of_.size())) return {};
  const int ca = cam_of_[a], cb = cam_of_[b];
  if (ca >= 0 && cb >= 0) {
    const int s = hcc_.slot(ca, cb);
    if (s < 0) return {};
    return {hcc_.block(s), cam_size(ca)};
  }
  if (ca < 0 && cb < 0) {
    if (a != b) return {};
    return {hpp_.data() + 9 * pt_of_[a], 3};
  }
  const int p = ca < 0 ? pt_of_[a] : pt_of_[b];
  const int c = ca < 0 ? cb : ca;
  const int* begin = obs_cam_.data() + obs_begin_[p];
  const int* end = obs_cam_.data() + obs_begin_[p + 1];
  const int* it = std::lower_bound(begin, end, c);
  if (it == end || *it != c) return {};
  const auto k = it - obs_cam_.data();
  return {hcp_.data() + obs_data_[k], obs_transposed_[k] ? 3 : cam_size(c)};
}

void SchurComplementSolver::set_zero() {
  hcc_.set_zero();
  std::fill(hpp_.begin(), hpp_.end(), 0.0);
  std::fill(hcp_.begin(), hcp_.end(), 0.0);
  factor_ok_ = false;
}

bool SchurComplementSolver::eliminate_point(int p, double lambda, double min_diagonal) {
  Matrix3d V = Map<const Matrix3d>(hpp_.data() + 9 * p);
  if (lambda != 0.0) {
    for (int i = 0; i < 3; ++i) V(i, i) += lambda * std::max(V(i, i), min_diagonal);
  }
  const Eigen::LLT<Matrix3d> llt(V);
  if (llt.info() != Eigen::Success) return false;
  Map<Matrix3d> Vinv(vinv_.data() + 9 * p);
  Vinv = llt.solve(Matrix3d::Identity());

  const int k0 = obs_begin_[p], k1 = obs_begin_[p + 1];
  for (int k = k0; k < k1; ++k) {
    const int cd = cam_size(obs_cam_[k]);
    const double* h = hcp_.data() + obs_data_[k];
    double* e = e_.data() + obs_data_[k];
    double* w = w_.data() + obs_data_[k];
    if (cd == 6) {
      if (obs_transposed_[k]) {
        MapMat<6, 3>{e} = CMapMat<3, 6>(h).transpose();
      } else {
        MapMat<6, 3>{e} = CMapMat<6, 3>(h);
      }
      MapMat<6, 3>(w).noalias() = CMapMat<6, 3>(e) * Vinv;
    } else {
      if (obs_transposed_[k]) {
        MapMat<Dynamic, 3>{e, cd, 3} = CMapMat<3, Dynamic>(h, 3, cd).transpose();
      } else {
        MapMat<Dynamic, 3>{e, cd, 3} = CMapMat<Dynamic, 3>(h, cd, 3);
      }
      MapMat<Dynamic, 3>(w, cd, 3).noalias() = CMapMat<Dynamic, 3>(e, cd, 3) * Vinv;
    }
  }
  const int* slot = pair_slot_.data() + pair_begin_[p];
  for (int ka = k0; ka < k1; ++ka) {
    const int na = cam_size(obs_cam_[ka]);
    for (int kb = ka; kb < k1; ++kb) {
      const int nb = cam_size(obs_cam_[kb]);
      subtract_outer(s_.block(*slot++), w_.data() + obs_data_[ka], e_.data() + obs_data_[kb], na,
                     nb);
    }
  }
  return true;
}

bool SchurComplementSolver::factorize(double lambda, double min_diagonal) {
  factor_ok_ = false;
  if (offset_.empty()) return false;
  std::ranges::copy(hcc_.block_values(), s_.block_values().begin());
  const int nc = static_cast<int>(cam_block_.size());
  if (lambda != 0.0) {
    for (int c = 0; c < nc; ++c) {
      double* d = s_.block(s_.slot(c, c));
      const int n = cam_size(c);
      for (int i = 0; i < n; ++i) d[i * n + i] += lambda * std::max(d[i * n + i], min_diagonal);
    }
  }
  for (int p = 0; p < eliminated_blocks(); ++p) {
    if (!eliminate_point(p, lambda, min_diagonal)) return false;
  }
  if (reduced_dim() == 0) {
    factor_ok_ = true;
    return true;
  }
  if (reduced_is_dense()) {
    for (int s = 0; s < s_.slots(); ++s) {
      const int i = s_.slot_row(s), j = s_.slot_col(s);
      const CMapMat<Dynamic, Dynamic> B(s_.block(s), cam_size(i), cam_size(j));
      s_dense_.block(s_.block_offset(i), s_.block_offset(j), cam_size(i), cam_size(j)) = B;
      if (i != j) {
        s_dense_.block(s_.block_offset(j), s_.block_offset(i), cam_size(j), cam_size(i)) =
            B.transpose();
      }
    }
    dense_llt_->compute(s_dense_);
    if (dense_llt_->info() != Eigen::Success) return false;
  } else if (sparse_llt_.factorize(s_.assemble()) != SparseStatus::kOk) {
    return false;
  }
  factor_ok_ = true;
  return true;
}

bool SchurComplementSolver::solve(std::span<const double> rhs, std::span<double> x) {
  if (!factor_ok_ || rhs.size() < static_cast<std::size_t>(rows()) ||
      x.size() < static_cast<std::size_t>(rows())) {
    return false;
  }
  const int nc = static_cast<int>(cam_block_.size());
  for (int c = 0; c < nc; ++c) {
    std::copy_n(rhs.data() + offset_[cam_block_[c]], cam_size(c),
                rc_.data() + hcc_.block_offset(c));
  }
  // bc − E P⁻¹ bp = bc − Σ_p Σ_k W_k bp
  for (int p = 0; p < eliminated_blocks(); ++p) {
    const Eigen::Vector3d bp = CMapMat<3, 1>(rhs.data() + offset_[point_block_[p]]);
    for (int k = obs_begin_[p]; k < obs_begin_[p + 1]; ++k) {
      const int c = obs_cam_[k];
      const int cd = cam_size(c);
      MapMat<Dynamic, 1>(rc_.data() + hcc_.block_offset(c), cd).noalias() -=
          CMapMat<Dynamic, 3>(w_.data() + obs_data_[k], cd, 3) * bp;
    }
  }
  const int ncd = reduced_dim();
  if (ncd > 0) {
    if (reduced_is_dense()) {
      std::ranges::copy(rc_, xc_.begin());
      Map<Eigen::VectorXd> xc(xc_.data(), ncd);
      dense_llt_->solveInPlace(xc);
    } else if (sparse_llt_.solve(rc_, xc_) != SparseStatus::kOk) {
      return false;
    }
  }
  for (int c = 0; c < nc; ++c) {
    std::copy_n(xc_.data() + hcc_.block_offset(c), cam_size(c), x.data() + offset_[cam_block_[c]]);
  }
  // dp = P⁻¹ (bp − Eᵀ dc)
  for (int p = 0; p < eliminated_blocks(); ++p) {
    Eigen::Vector3d t = CMapMat<3, 1>(rhs.data() + offset_[point_block_[p]]);
    for (int k = obs_begin_[p]; k < obs_begin_[p + 1]; ++k) {
      const int c = obs_cam_[k];
      const int cd = cam_size(c);
      t.noalias() -= CMapMat<Dynamic, 3>(e_.data() + obs_data_[k], cd, 3).transpose() *
                     CMapMat<Dynamic, 1>(xc_.data() + hcc_.block_offset(c), cd);
    }
    MapMat<3, 1>(x.data() + offset_[point_block_[p]]).noalias() =
        CMapMat<3, 3>(vinv_.data() + 9 * p) * t;
  }
  return true;
}

void SchurComplementSolver::multiply(std::span<const double> x, std::span<double> y) const {
  const int nc = static_cast<int>(cam_block_.size());
  for (int c = 0; c < nc; ++c) {
    std::copy_n(x.data() + offset_[cam_block_[c]], cam_size(c), mx_.data() + hcc_.block_offset(c));
  }
  hcc_.multiply(mx_, my_);
  for (int c = 0; c < nc; ++c) {
    std::copy_n(my_.data() + hcc_.block_offset(c), cam_size(c), y.data() + offset_[cam_block_[c]]);
  }
  for (int p = 0; p < eliminated_blocks(); ++p) {
    const int op = offset_[point_block_[p]];
    const Eigen::Vector3d xp = CMapMat<3, 1>(x.data() + op);
    Eigen::Vector3d yp = CMapMat<3, 3>(hpp_.data() + 9 * p) * xp;
    for (int k = obs_begin_[p]; k < obs_begin_[p + 1]; ++k) {
      const int c = obs_cam_[k];
      const int cd = cam_size(c);
      const int oc = offset_[cam_block_[c]];
      const double* h = hcp_.data() + obs_data_[k];
      const CMapMat<Dynamic, 1> xc(x.data() + oc, cd);
      MapMat<Dynamic, 1> yc(y.data() + oc, cd);
      if (obs_transposed_[k]) {  // stored H_pc (3 x cd)
        const CMapMat<3, Dynamic> Hpc(h, 3, cd);
        yp.noalias() += Hpc * xc;
        yc.noalias() += Hpc.transpose() * xp;
      } else {  // stored H_cp (cd x 3)
        const CMapMat<Dynamic, 3> Hcp(h, cd, 3);
        yp.noalias() += Hcp.transpose() * xc;
        yc.noalias() += Hcp * xp;
      }
    }
    MapMat<3, 1>(y.data() + op) = yp;
  }
}

bool SchurComplementSolver::inverse_block(int a, int b, Eigen::Ref<Eigen::MatrixXd> out) {
  const int nb = static_cast<int>(cam_of_.size());
  if (!factor_ok_ || a < 0 || b < 0 || a >= nb || b >= nb) return false;
  const int da = offset_[a + 1] - offset_[a];
  const int db = offset_[b + 1] - offset_[b];
  if (out.rows() != da || out.cols() != db) return false;
  for (int t = 0; t < db; ++t) {
    std::ranges::fill(unit_, 0.0);
    unit_[offset_[b] + t] = 1.0;
    if (!solve(unit_, column_)) return false;
    out.col(t) = CMapMat<Dynamic, 1>(column_.data() + offset_[a], da);
  }
  return true;
}

Eigen::MatrixXd SchurComplementSolver::to_dense() const {
  const int n = rows();
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(n, n);
  const Eigen::MatrixXd C = hcc_.to_dense();
  const int nc = static_cast<int>(cam_block_.size());
  for (int c1 = 0; c1 < nc; ++c1) {
    for (int c2 = 0; c2 < nc; ++c2) {
      H.block(offset_[cam_block_[c1]], offset_[cam_block_[c2]], cam_size(c1), cam_size(c2)) =
          C.block(hcc_.block_offset(c1), hcc_.block_offset(c2), cam_size(c1), cam_size(c2));
    }
  }
  for (int p = 0; p < eliminated_blocks(); ++p) {
    const int op = offset_[point_block_[p]];
    H.block<3, 3>(op, op) = CMapMat<3, 3>(hpp_.data() + 9 * p);
    for (int k = obs_begin_[p]; k < obs_begin_[p + 1]; ++k) {
      const int c = obs_cam_[k];
      const int cd = cam_size(c);
      const int oc = offset_[cam_block_[c]];
      Eigen::MatrixXd E(cd, 3);
      if (obs_transposed_[k]) {
        E = CMapMat<3, Dynamic>(hcp_.data() + obs_data_[k], 3, cd).transpose();
      } else {
        E = CMapMat<Dynamic, 3>(hcp_.data() + obs_data_[k], cd, 3);
      }
      H.block(oc, op, cd, 3) = E;
      H.block(op, oc, 3, cd) = E.transpose();
    }
  }
  return H;
}

}  // namespace relazy::solver
