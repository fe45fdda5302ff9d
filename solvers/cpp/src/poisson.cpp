#include "poisson.hpp"

#include <algorithm>
#include <cmath>

#include "parallel.hpp"

namespace flipcore {
namespace {

constexpr double kMicTau = 0.97;     // docs/method.md
constexpr double kMicSafety = 0.25;  // sigma: fall back to the plain diagonal below this

std::ptrdiff_t offset(const Dims& d, int axis) { return d.stride(axis); }

void multiply(const PoissonWorkspace& ws, const std::vector<double>& in, std::vector<double>& out, int threads) {
  const Dims& d = ws.dims;
  const std::ptrdiff_t st[3] = {offset(d, 0), offset(d, 1), offset(d, 2)};
  parallel_for(ws.cells.size(), threads, [&](std::size_t n) {
    const std::size_t i = ws.cells[n];
    const std::uint8_t c = ws.coupled[i];
    double sum = ws.diagonal[i] * in[i];
    for (int a = 0; a < 3; ++a) {
      if (c & neighbour_bit(a, 0)) sum -= in[i - st[a]];
      if (c & neighbour_bit(a, 1)) sum -= in[i + st[a]];
    }
    out[i] = sum;
  });
}

void build_incomplete_cholesky(PoissonWorkspace& ws, double tau) {
  const Dims& d = ws.dims;
  const std::ptrdiff_t st[3] = {offset(d, 0), offset(d, 1), offset(d, 2)};
  for (std::uint32_t i : ws.cells) {
    double e = ws.diagonal[i];
    for (int a = 0; a < 3; ++a) {
      if (!(ws.coupled[i] & neighbour_bit(a, 0))) continue;
      const std::size_t n = i - st[a];
      const double pn2 = ws.precon[n] * ws.precon[n];
      int others = 0;  // couplings of n towards its other upper neighbours
      for (int b = 0; b < 3; ++b)
        if (b != a && (ws.coupled[n] & neighbour_bit(b, 1))) ++others;
      e -= pn2 + tau * others * pn2;
    }
    if (e < kMicSafety * ws.diagonal[i]) e = ws.diagonal[i];
    ws.precon[i] = 1.0 / std::sqrt(e);
  }
}

// z = M^-1 r with M = (L D^-1/2)(L D^-1/2)^T; the two sweeps are sequential.
void apply_incomplete_cholesky(PoissonWorkspace& ws) {
  const Dims& d = ws.dims;
  const std::ptrdiff_t st[3] = {offset(d, 0), offset(d, 1), offset(d, 2)};
  std::vector<double>& q = ws.q;  // forward result (q is free between matvecs)
  for (std::uint32_t i : ws.cells) {
    double t = ws.r[i];
    const std::uint8_t c = ws.coupled[i];
    for (int a = 0; a < 3; ++a)
      if (c & neighbour_bit(a, 0)) t += ws.precon[i - st[a]] * q[i - st[a]];
    q[i] = t * ws.precon[i];
  }
  for (auto it = ws.cells.rbegin(); it != ws.cells.rend(); ++it) {
    const std::uint32_t i = *it;
    double t = q[i];
    const std::uint8_t c = ws.coupled[i];
    for (int a = 0; a < 3; ++a)
      if (c & neighbour_bit(a, 1)) t += ws.precon[i] * ws.z[i + st[a]];
    ws.z[i] = t * ws.precon[i];
  }
}

void precondition(PoissonWorkspace& ws, Preconditioner kind, int threads) {
  if (kind == Preconditioner::none) {
    parallel_for(ws.cells.size(), threads, [&](std::size_t n) { ws.z[ws.cells[n]] = ws.r[ws.cells[n]]; });
    return;
  }
  apply_incomplete_cholesky(ws);
}

double dot(const std::vector<double>& a, const std::vector<double>& b, int threads) {
  return deterministic_sum(a.size(), threads, [&](std::size_t i) { return a[i] * b[i]; });
}

double residual_norm(PoissonWorkspace& ws, int threads) {
  multiply(ws, ws.x, ws.q, threads);
  return std::sqrt(deterministic_sum(ws.cells.size(), threads, [&](std::size_t n) {
    const std::size_t i = ws.cells[n];
    const double e = ws.b[i] - ws.q[i];
    return e * e;
  }));
}

}  // namespace

void PoissonWorkspace::reset(const Dims& d, double diagonal_shift) {
  dims = d;
  shift = diagonal_shift;
  const std::size_t n = d.size();
  open.assign(n, 0);
  unknown.assign(n, 0);
  coupled.assign(n, 0);
  b.assign(n, 0.0);
  for (std::vector<double>* v : {&diagonal, &precon, &x, &r, &z, &s, &q}) v->assign(n, 0.0);
  cells.clear();
}

void PoissonWorkspace::finalize(int threads) {
  const std::ptrdiff_t st[3] = {offset(dims, 0), offset(dims, 1), offset(dims, 2)};
  for (std::size_t i = 0; i < unknown.size(); ++i)
    if (unknown[i]) cells.push_back(std::uint32_t(i));
  parallel_for(cells.size(), threads, [&](std::size_t n) {
    const std::size_t i = cells[n];
    std::uint8_t c = 0;
    int count = 0;
    for (int a = 0; a < 3; ++a)
      for (int up = 0; up < 2; ++up) {
        const std::uint8_t bit = neighbour_bit(a, up);
        if (!(open[i] & bit)) continue;
        ++count;
        const std::size_t nb = up ? i + st[a] : i - st[a];
        if (unknown[nb]) c |= bit;
      }
    coupled[i] = c;
    diagonal[i] = shift + count;
  });
}

SolveResult solve_pcg(PoissonWorkspace& ws, const SolveSettings& settings, int threads) {
  SolveResult result;
  std::fill(ws.x.begin(), ws.x.end(), 0.0);
  const double b_norm = std::sqrt(dot(ws.b, ws.b, threads));
  if (ws.cells.empty() || b_norm == 0.0) return result;
  if (settings.preconditioner != Preconditioner::none)
    build_incomplete_cholesky(ws, settings.preconditioner == Preconditioner::mic0 ? kMicTau : 0.0);
  ws.r = ws.b;
  precondition(ws, settings.preconditioner, threads);
  ws.s = ws.z;
  double sigma = dot(ws.r, ws.z, threads);
  const double target = settings.tolerance * b_norm;
  const std::size_t n = ws.x.size();
  for (int it = 1; it <= settings.max_iterations; ++it) {
    multiply(ws, ws.s, ws.q, threads);
    const double sq = dot(ws.s, ws.q, threads);
    if (!(sq > 0.0)) break;  // breakdown: the direction carries no energy
    const double alpha = sigma / sq;
    parallel_for(n, threads, [&](std::size_t i) {
      ws.x[i] += alpha * ws.s[i];
      ws.r[i] -= alpha * ws.q[i];
    });
    result.iterations = it;
    if (std::sqrt(dot(ws.r, ws.r, threads)) <= target) break;
    precondition(ws, settings.preconditioner, threads);
    const double sigma_new = dot(ws.r, ws.z, threads);
    const double beta = sigma_new / sigma;
    sigma = sigma_new;
    parallel_for(n, threads, [&](std::size_t i) { ws.s[i] = ws.z[i] + beta * ws.s[i]; });
  }
  result.residual = residual_norm(ws, threads) / b_norm;
  return result;
}

}  // namespace flipcore
