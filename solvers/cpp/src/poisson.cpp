#include "poisson.hpp"

#include <algorithm>
#include <cmath>

#include "parallel.hpp"

namespace flipcore {
namespace {

constexpr double kMicTau = 0.97;     // docs/method.md
constexpr double kMicSafety = 0.25;  // sigma: fall back to the plain diagonal below this
// Below this many unknowns the vector operations run on one thread: a CG
// iteration has ~8 barriers around work the serial MIC(0) sweeps dominate, so
// threads gain little and lose a lot when the machine is shared.
constexpr std::size_t kParallelUnknowns = std::size_t(1) << 18;

void multiply(const PoissonWorkspace& ws, const std::vector<double>& in, std::vector<double>& out, int threads) {
  const std::int32_t* nb = ws.neighbours.data();
  parallel_for(ws.cells.size(), threads, [&](std::size_t n) {
    const std::int32_t* k = nb + 6 * n;
    out[n] = ws.diagonal[n] * in[n] - ((in[k[0]] + in[k[1]]) + (in[k[2]] + in[k[3]]) + (in[k[4]] + in[k[5]]));
  });
}

void build_incomplete_cholesky(PoissonWorkspace& ws, double tau) {
  const std::size_t count = ws.cells.size();
  for (std::size_t i = 0; i < count; ++i) {
    double e = ws.diagonal[i];
    for (int a = 0; a < 3; ++a) {
      const std::int32_t n = ws.neighbours[6 * i + 2 * a];
      if (std::size_t(n) == count) continue;
      const double pn2 = ws.precon[std::size_t(n)] * ws.precon[std::size_t(n)];
      int others = 0;  // couplings of n towards its upper neighbours along the other axes
      for (int b = 0; b < 3; ++b)
        if (b != a && ws.coupled(std::size_t(n), b, 1)) ++others;
      e -= pn2 * (1.0 + tau * others);
    }
    if (e < kMicSafety * ws.diagonal[i]) e = ws.diagonal[i];
    ws.precon[i] = 1.0 / std::sqrt(e);
  }
}

// z = M^-1 r with M = (L D^-1/2)(L D^-1/2)^T; the two sweeps are sequential.
void apply_incomplete_cholesky(PoissonWorkspace& ws) {
  const std::size_t count = ws.cells.size();
  const std::int32_t* nb = ws.neighbours.data();
  const double* precon = ws.precon.data();
  double* q = ws.q.data();  // forward result (q is free between matvecs)
  double* z = ws.z.data();
  // Uncoupled neighbours point at the zero sentinel (precon, q and z are 0 there).
  for (std::size_t i = 0; i < count; ++i) {
    const std::int32_t* k = nb + 6 * i;
    q[i] = (ws.r[i] + precon[k[0]] * q[k[0]] + precon[k[2]] * q[k[2]] + precon[k[4]] * q[k[4]]) * precon[i];
  }
  for (std::size_t i = count; i-- > 0;) {
    const std::int32_t* k = nb + 6 * i;
    z[i] = (q[i] + precon[i] * (z[k[1]] + z[k[3]] + z[k[5]])) * precon[i];
  }
}

void precondition(PoissonWorkspace& ws, Preconditioner kind) {
  if (kind == Preconditioner::none) ws.z = ws.r;
  else apply_incomplete_cholesky(ws);
}

double dot(const std::vector<double>& a, const std::vector<double>& b, int threads) {
  return deterministic_sum(a.size(), threads, [&](std::size_t i) { return a[i] * b[i]; });
}

}  // namespace

void PoissonWorkspace::reset(const Dims& d, double diagonal_shift) {
  dims = d;
  shift = diagonal_shift;
  const std::size_t n = d.size();
  open.assign(n, 0);
  unknown.assign(n, 0);
  b.assign(n, 0.0);
  x.assign(n, 0.0);
  cells.clear();
}

namespace {

// docs/method.md, "Closed, completely filled containers": a pure-Neumann system
// (no unknown has an open neighbour outside the set) is singular.
bool is_closed(const PoissonWorkspace& ws) {
  const std::ptrdiff_t st[3] = {ws.dims.stride(0), ws.dims.stride(1), ws.dims.stride(2)};
  for (std::size_t i = 0; i < ws.unknown.size(); ++i) {
    if (!ws.unknown[i]) continue;
    for (int a = 0; a < 3; ++a)
      for (int up = 0; up < 2; ++up)
        if ((ws.open[i] & neighbour_bit(a, up)) && !ws.unknown[up ? i + st[a] : i - st[a]]) return false;
  }
  return true;
}

// A closed system is solvable only if its right-hand side sums to zero. The
// pressure's does (zero flux through solid faces); the density solve's
// max(0, ratio - 1) does not, and without this the pinned cell would absorb
// the whole excess and become a sink. Subtracting the mean over the set makes
// over-dense cells push and the rest absorb; then the unknown with the lowest
// index is fixed at 0 and its equation dropped (it holds anyway).
void pin_if_closed(PoissonWorkspace& ws) {
  if (!is_closed(ws)) return;
  double sum = 0.0;
  std::size_t count = 0, first = ws.unknown.size();
  for (std::size_t i = 0; i < ws.unknown.size(); ++i)
    if (ws.unknown[i]) {
      sum += ws.b[i];
      ++count;
      first = std::min(first, i);
    }
  if (count == 0) return;
  const double mean = sum / double(count);
  for (std::size_t i = 0; i < ws.unknown.size(); ++i)
    if (ws.unknown[i]) ws.b[i] -= mean;
  ws.unknown[first] = 0;  // now a Dirichlet neighbour of the rest
}

}  // namespace

void PoissonWorkspace::finalize(int threads) {
  const std::ptrdiff_t st[3] = {dims.stride(0), dims.stride(1), dims.stride(2)};
  if (shift == 0.0) pin_if_closed(*this);  // a positive shift (viscosity) is never singular
  compact.assign(unknown.size(), -1);
  for (std::size_t i = 0; i < unknown.size(); ++i)
    if (unknown[i]) {
      compact[i] = std::int32_t(cells.size());
      cells.push_back(std::uint32_t(i));
    }
  const std::size_t m = cells.size();
  for (std::size_t i = 0; i < compact.size(); ++i)
    if (compact[i] < 0) compact[i] = std::int32_t(m);  // off the unknowns: the sentinel
  neighbours.assign(6 * m, std::int32_t(m));
  diagonal.assign(m, 0.0);
  for (std::vector<double>* v : {&precon, &xc, &bc, &r, &z, &s, &q}) v->assign(m + 1, 0.0);
  parallel_for(m, threads, [&](std::size_t n) {
    const std::size_t i = cells[n];
    int count = 0;
    for (int a = 0; a < 3; ++a)
      for (int up = 0; up < 2; ++up) {
        if (!(open[i] & neighbour_bit(a, up))) continue;
        ++count;
        neighbours[6 * n + 2 * a + up] = compact[up ? i + st[a] : i - st[a]];  // m if not an unknown
      }
    diagonal[n] = shift + count;
    bc[n] = b[i];
  });
}

SolveResult solve_pcg(PoissonWorkspace& ws, const SolveSettings& settings, int threads) {
  SolveResult result;
  const std::size_t m = ws.cells.size();
  if (m < kParallelUnknowns) threads = 1;
  std::fill(ws.xc.begin(), ws.xc.end(), 0.0);
  std::fill(ws.x.begin(), ws.x.end(), 0.0);
  const double b_norm = std::sqrt(dot(ws.bc, ws.bc, threads));
  if (m == 0 || b_norm == 0.0) return result;
  if (settings.preconditioner != Preconditioner::none)
    build_incomplete_cholesky(ws, settings.preconditioner == Preconditioner::mic0 ? kMicTau : 0.0);
  ws.r = ws.bc;
  precondition(ws, settings.preconditioner);
  ws.s = ws.z;
  double sigma = dot(ws.r, ws.z, threads);
  const double target = settings.tolerance * b_norm;
  for (int it = 1; it <= settings.max_iterations; ++it) {
    multiply(ws, ws.s, ws.q, threads);
    const double sq = dot(ws.s, ws.q, threads);
    if (!(sq > 0.0)) break;  // breakdown: the direction carries no energy
    const double alpha = sigma / sq;
    parallel_for(m, threads, [&](std::size_t i) {
      ws.xc[i] += alpha * ws.s[i];
      ws.r[i] -= alpha * ws.q[i];
    });
    result.iterations = it;
    if (std::sqrt(dot(ws.r, ws.r, threads)) <= target) break;
    precondition(ws, settings.preconditioner);
    const double sigma_new = dot(ws.r, ws.z, threads);
    const double beta = sigma_new / sigma;
    sigma = sigma_new;
    parallel_for(m, threads, [&](std::size_t i) { ws.s[i] = ws.z[i] + beta * ws.s[i]; });
  }
  multiply(ws, ws.xc, ws.q, threads);
  double r2 = 0.0;
  for (std::size_t i = 0; i < m; ++i) r2 += (ws.bc[i] - ws.q[i]) * (ws.bc[i] - ws.q[i]);
  result.residual = std::sqrt(r2) / b_norm;
  for (std::size_t i = 0; i < m; ++i) ws.x[ws.cells[i]] = ws.xc[i];
  return result;
}

}  // namespace flipcore
