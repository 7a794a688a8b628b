#include "estimator/solver/problem.hpp"

namespace relazy::solver {

void Problem::reserve(int max_variables, int max_terms, int max_incidences) {
  vars_.reserve(max_variables);
  constant_cache_.reserve(max_variables);
  free_vars_.reserve(max_variables);
  dims_.reserve(max_variables);
  offsets_.reserve(max_variables);
  kinds_.reserve(max_variables);
  terms_.reserve(max_terms);
  term_offsets_.reserve(max_terms + 1);
  slot_offsets_.reserve(max_terms);
  term_vars_.reserve(max_incidences);
  // A term with b blocks needs b + b (b + 1) / 2 slots, at most 4 b + 1 for b <= 5.
  slots_.reserve(4 * max_incidences + max_terms);
}

bool Problem::add_variable(StateVar* var) {
  if (var == nullptr || var->owner_ == this) return false;
  var->owner_ = this;
  var->index_ = -1;
  vars_.push_back(var);
  constant_cache_.push_back(var->is_constant());
  structure_changed_ = true;
  return true;
}

bool Problem::add_cost_term(CostTerm* term) {
  if (term == nullptr || !term->valid()) return false;
  for (const StateVar* v : term->variables()) {
    if (v->owner_ != this) return false;
  }
  terms_.push_back(term);
  structure_changed_ = true;
  return true;
}

void Problem::clear() {
  for (StateVar* v : vars_) {
    if (v->owner_ == this) {
      v->owner_ = nullptr;
      v->index_ = -1;
    }
  }
  vars_.clear();
  terms_.clear();
  constant_cache_.clear();
  structure_changed_ = true;
}

bool Problem::evaluate_cost(double* cost) const {
  double sum = 0.0;
  for (const CostTerm* t : terms_) {
    double c;
    if (!t->cost(&c)) return false;
    sum += c;
  }
  *cost = sum;
  return true;
}

void Problem::prepare(LinearSolver& linear) {
  bool changed = structure_changed_ || analyzed_for_ != &linear;
  for (std::size_t i = 0; i < vars_.size(); ++i) {
    StateVar* v = vars_[i];
    if (v->owner_ != this || constant_cache_[i] != static_cast<char>(v->is_constant())) {
      changed = true;
    }
  }
  if (!changed) return;

  free_vars_.clear();
  dims_.clear();
  offsets_.clear();
  kinds_.clear();
  total_dim_ = 0;
  for (std::size_t i = 0; i < vars_.size(); ++i) {
    StateVar* v = vars_[i];
    v->owner_ = this;
    constant_cache_[i] = v->is_constant();
    if (v->is_constant()) {
      v->index_ = -1;
      continue;
    }
    v->index_ = static_cast<int>(free_vars_.size());
    free_vars_.push_back(v);
    dims_.push_back(v->dim());
    offsets_.push_back(total_dim_);
    kinds_.push_back(v->kind());
    total_dim_ += v->dim();
  }

  term_offsets_.clear();
  term_vars_.clear();
  for (const CostTerm* t : terms_) {
    term_offsets_.push_back(static_cast<int>(term_vars_.size()));
    for (const StateVar* v : t->variables()) {
      if (v->index_ >= 0) term_vars_.push_back(v->index_);
    }
  }
  term_offsets_.push_back(static_cast<int>(term_vars_.size()));

  ProblemStructure s;
  s.total_dim = total_dim_;
  s.dims = dims_;
  s.offsets = offsets_;
  s.kinds = kinds_;
  s.term_offsets = term_offsets_;
  s.term_vars = term_vars_;
  linear.analyze(s);
  analyzed_for_ = &linear;

  if (g_.size() < total_dim_) g_.resize(total_dim_);
  slot_offsets_.clear();
  slots_.clear();
  for (const CostTerm* t : terms_) {
    slot_offsets_.push_back(static_cast<int>(slots_.size()));
    const auto vars = t->variables();
    for (const StateVar* v : vars) {
      slots_.push_back(v->index_ >= 0 ? BlockRef{g_.data() + offsets_[v->index_], 1} : BlockRef{});
    }
    for (std::size_t i = 0; i < vars.size(); ++i) {
      for (std::size_t j = i; j < vars.size(); ++j) {
        const int a = vars[i]->index_, b = vars[j]->index_;
        if (a < 0 || b < 0) {
          slots_.push_back(BlockRef{});
        } else {
          slots_.push_back(linear.hessian_block(std::min(a, b), std::max(a, b)));
        }
      }
    }
  }
  structure_changed_ = false;
}

bool Problem::linearize(LinearSolver& linear, double* cost) {
  linear.set_zero();
  g_.head(total_dim_).setZero();
  double sum = 0.0;
  for (std::size_t t = 0; t < terms_.size(); ++t) {
    const BlockRef* grad = slots_.data() + slot_offsets_[t];
    const BlockRef* hess = grad + terms_[t]->variables().size();
    double c;
    if (!terms_[t]->linearize(grad, hess, &c)) return false;
    sum += c;
  }
  *cost = sum;
  return true;
}

void Problem::plus(Eigen::Ref<const Eigen::VectorXd> dx) {
  for (std::size_t i = 0; i < free_vars_.size(); ++i) free_vars_[i]->plus(dx.data() + offsets_[i]);
}

void Problem::save() {
  for (StateVar* v : free_vars_) v->save();
}

void Problem::restore() {
  for (StateVar* v : free_vars_) v->restore();
}

int Problem::offset_of(const StateVar& var) const {
  if (var.owner_ != this || var.index_ < 0) return -1;
  return offsets_[var.index_];
}

}  // namespace relazy::solver
