#include "multigrid.hpp"

#include <algorithm>

#include "spin_barrier.hpp"

namespace flipcore {
namespace {

constexpr std::uint8_t kInactive = 0, kUnknown = 1, kDirichlet = 2;
// The coarse operator is the 7-point one rediscretised at 2h, (2h)^2 L against
// the fine h^2 L, for which the children's residual sum would be halved (0.5);
// 0.4 took the fewest CG iterations on dense_blob and the 3D dam break (0.25,
// the Galerkin value of piecewise-constant transfers, 16 against 12 on the dam
// break at refine 2; 0.5 14.7; 0.75 21.7).
constexpr double kRestrictScale = 0.4;
constexpr int kCoarsestCells = 512;  // stop coarsening below this many cells
constexpr int kCoarsestSweeps = 8;   // symmetric red-black pairs on the coarsest level
// Below this many cells a level runs on thread 0 alone (a barrier costs more).
constexpr std::size_t kSerialCells = 8192;

struct Span {
  std::size_t begin, end;
};
Span split(std::size_t n, int t, int parts) { return {n * t / parts, n * (t + 1) / parts}; }

Dims coarser(const Dims& d) { return {(d.nx + 1) / 2, (d.ny + 1) / 2, (d.nz + 1) / 2}; }

void label_coarse(const MultigridLevel& fine, MultigridLevel& coarse) {
  const Dims f = fine.dims, c = coarse.dims;
  coarse.type.assign(c.size(), kInactive);
  for (int k = 0; k < f.nz; ++k)
    for (int j = 0; j < f.ny; ++j)
      for (int i = 0; i < f.nx; ++i) {
        const std::uint8_t child = fine.type[f.index(i, j, k)];
        std::uint8_t& label = coarse.type[c.index(i / 2, j / 2, k / 2)];
        if (child == kDirichlet) label = kDirichlet;
        else if (child == kUnknown && label == kInactive) label = kUnknown;
      }
  coarse.diagonal.assign(c.size(), 0.0);
  for (int k = 0; k < c.nz; ++k)
    for (int j = 0; j < c.ny; ++j)
      for (int i = 0; i < c.nx; ++i) {
        const std::size_t at = c.index(i, j, k);
        if (coarse.type[at] != kUnknown) continue;
        const int p[3] = {i, j, k}, n[3] = {c.nx, c.ny, c.nz};
        int count = 0;
        for (int a = 0; a < 3; ++a) {
          if (p[a] > 0 && coarse.type[at - c.stride(a)] != kInactive) ++count;
          if (p[a] + 1 < n[a] && coarse.type[at + c.stride(a)] != kInactive) ++count;
        }
        coarse.diagonal[at] = count;
      }
  coarse.x.assign(c.size(), 0.0);
  coarse.b.assign(c.size(), 0.0);
  coarse.residual.assign(c.size(), 0.0);
}

// Sum over the unknown neighbours of box cell `at` of x (the coupled ones: -1
// in the operator). x is 0 off the unknowns (restrict_to clears it, smoothing
// and prolongation write unknowns only), so only the box ends are tested.
double neighbour_sum(const MultigridLevel& l, std::size_t at, int i, int j, int k) {
  const Dims& d = l.dims;
  const double* x = l.x.data();
  const std::ptrdiff_t sy = d.stride(1), sz = d.stride(2);
  return ((i > 0 ? x[at - 1] : 0.0) + (i + 1 < d.nx ? x[at + 1] : 0.0)) +
         ((j > 0 ? x[at - sy] : 0.0) + (j + 1 < d.ny ? x[at + sy] : 0.0)) +
         ((k > 0 ? x[at - sz] : 0.0) + (k + 1 < d.nz ? x[at + sz] : 0.0));
}

// One Gauss-Seidel sweep over the cells of one colour, z planes [k0, k1).
void smooth_box(MultigridLevel& l, int colour, int k0, int k1) {
  const Dims& d = l.dims;
  for (int k = k0; k < k1; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = (colour + j + k) & 1; i < d.nx; i += 2) {
        const std::size_t at = d.index(i, j, k);
        if (l.type[at] != kUnknown) continue;
        l.x[at] = (l.b[at] + neighbour_sum(l, at, i, j, k)) / l.diagonal[at];
      }
}

void residual_box(MultigridLevel& l, int k0, int k1) {
  const Dims& d = l.dims;
  for (int k = k0; k < k1; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const std::size_t at = d.index(i, j, k);
        l.residual[at] = l.type[at] == kUnknown
                             ? l.b[at] - (l.diagonal[at] * l.x[at] - neighbour_sum(l, at, i, j, k))
                             : 0.0;
      }
}

// b of the coarse level from the fine residual (`fine_residual(box index)`), x = 0.
template <typename FineResidual>
void restrict_to(const Dims& f, MultigridLevel& coarse, int k0, int k1, FineResidual fine_residual) {
  const Dims& c = coarse.dims;
  for (int k = k0; k < k1; ++k)
    for (int j = 0; j < c.ny; ++j)
      for (int i = 0; i < c.nx; ++i) {
        const std::size_t at = c.index(i, j, k);
        coarse.x[at] = 0.0;
        if (coarse.type[at] != kUnknown) {
          coarse.b[at] = 0.0;
          continue;
        }
        double sum = 0.0;
        for (int dk = 0; dk < 2 && 2 * k + dk < f.nz; ++dk)
          for (int dj = 0; dj < 2 && 2 * j + dj < f.ny; ++dj)
            for (int di = 0; di < 2 && 2 * i + di < f.nx; ++di)
              sum += fine_residual(f.index(2 * i + di, 2 * j + dj, 2 * k + dk));
        coarse.b[at] = kRestrictScale * sum;
      }
}

void prolong_box(const MultigridLevel& coarse, MultigridLevel& fine, int k0, int k1) {
  const Dims& f = fine.dims;
  const Dims& c = coarse.dims;
  for (int k = k0; k < k1; ++k)
    for (int j = 0; j < f.ny; ++j)
      for (int i = 0; i < f.nx; ++i) {
        const std::size_t at = f.index(i, j, k);
        if (fine.type[at] == kUnknown) fine.x[at] += coarse.x[c.index(i / 2, j / 2, k / 2)];
      }
}

}  // namespace

void Multigrid::build(const PoissonWorkspace& ws) {
  const Dims d = ws.dims;
  const std::size_t m = ws.cells.size();
  if (levels.empty()) levels.resize(1);
  MultigridLevel& top = levels[0];
  top.dims = d;
  top.type.assign(d.size(), kInactive);
  for (std::size_t n = 0; n < m; ++n) top.type[ws.cells[n]] = kUnknown;
  for (std::size_t n = 0; n < m; ++n) {  // open neighbours off the unknowns: x = 0 there
    const std::size_t c = ws.cells[n];
    for (int a = 0; a < 3; ++a)
      for (int up = 0; up < 2; ++up) {
        if (!(ws.open[c] & neighbour_bit(a, up))) continue;
        const std::size_t nb = up ? c + d.stride(a) : c - d.stride(a);
        if (!ws.unknown[nb]) top.type[nb] = kDirichlet;
      }
  }
  // Room for every box cell, so that a growing fluid does not allocate in a step.
  for (std::vector<std::uint32_t>& list : colour) {
    list.reserve(d.size());
    list.clear();
  }
  parent.reserve(d.size());
  residual.reserve(d.size() + 1);
  for (std::size_t n = 0; n < m; ++n) {
    const std::size_t c = ws.cells[n];
    const int i = int(c % d.nx), j = int((c / d.nx) % d.ny), k = int(c / (std::size_t(d.nx) * d.ny));
    colour[(i + j + k) & 1].push_back(std::uint32_t(n));
  }
  used_levels = 1;
  Dims next = coarser(d);
  while (levels[std::size_t(used_levels) - 1].dims.size() > std::size_t(kCoarsestCells) &&
         next.size() < levels[std::size_t(used_levels) - 1].dims.size()) {
    if (levels.size() <= std::size_t(used_levels)) levels.emplace_back();
    levels[std::size_t(used_levels)].dims = next;
    label_coarse(levels[std::size_t(used_levels) - 1], levels[std::size_t(used_levels)]);
    ++used_levels;
    next = coarser(next);
  }
  parent.resize(m);
  if (used_levels > 1) {
    const Dims c = levels[1].dims;
    for (std::size_t n = 0; n < m; ++n) {
      const std::size_t b = ws.cells[n];
      const int i = int(b % d.nx), j = int((b / d.nx) % d.ny), k = int(b / (std::size_t(d.nx) * d.ny));
      parent[n] = std::uint32_t(c.index(i / 2, j / 2, k / 2));
    }
  }
  residual.assign(m + 1, 0.0);
}

void Multigrid::apply(PoissonWorkspace& ws, int t, SpinBarrier& barrier) {
  const int parts = barrier.parts();
  const std::size_t m = ws.cells.size();
  const std::int32_t* nb = ws.neighbours.data();
  const double *r = ws.r.data(), *diagonal = ws.diagonal.data();
  double* z = ws.z.data();
  auto sweep_top = [&](int c) {
    const std::vector<std::uint32_t>& list = colour[c];
    const Span own = split(list.size(), t, parts);
    for (std::size_t q = own.begin; q < own.end; ++q) {
      const std::size_t n = list[q];
      const std::int32_t* k = nb + 6 * n;
      z[n] = (r[n] + ((z[k[0]] + z[k[1]]) + (z[k[2]] + z[k[3]]) + (z[k[4]] + z[k[5]]))) / diagonal[n];
    }
    barrier.wait();
  };
  const Span own = split(m, t, parts);
  for (std::size_t n = own.begin; n < own.end; ++n) z[n] = 0.0;
  barrier.wait();
  sweep_top(0);
  sweep_top(1);
  if (used_levels > 1) {
    for (std::size_t n = own.begin; n < own.end; ++n) {
      const std::int32_t* k = nb + 6 * n;
      residual[n] = r[n] - (diagonal[n] * z[n] - ((z[k[0]] + z[k[1]]) + (z[k[2]] + z[k[3]]) + (z[k[4]] + z[k[5]])));
    }
    barrier.wait();
    // Down: restrict, smooth; the coarsest level is smoothed to near convergence.
    for (int l = 1; l < used_levels; ++l) {
      MultigridLevel& level = levels[std::size_t(l)];
      const bool serial = level.dims.size() < kSerialCells;
      if (serial && t != 0) continue;
      const int parts_here = serial ? 1 : parts;
      const int tt = serial ? 0 : t;
      const Span planes = split(std::size_t(level.dims.nz), tt, parts_here);
      const int k0 = int(planes.begin), k1 = int(planes.end);
      auto sync = [&] {
        if (!serial) barrier.wait();
      };
      const Dims fine = levels[std::size_t(l) - 1].dims;
      if (l == 1) {
        const std::int32_t* compact = ws.compact.data();
        const double* res = residual.data();
        restrict_to(fine, level, k0, k1, [&](std::size_t c) { return res[compact[c]]; });
      } else {
        const double* res = levels[std::size_t(l) - 1].residual.data();
        restrict_to(fine, level, k0, k1, [&](std::size_t c) { return res[c]; });
      }
      sync();
      const int pairs = l + 1 == used_levels ? kCoarsestSweeps : 1;
      for (int p = 0; p < pairs; ++p) {
        smooth_box(level, 0, k0, k1);
        sync();
        smooth_box(level, 1, k0, k1);
        sync();
        if (l + 1 == used_levels) {  // symmetric: black then red on the way back
          smooth_box(level, 1, k0, k1);
          sync();
          smooth_box(level, 0, k0, k1);
          sync();
        }
      }
      if (l + 1 < used_levels) {
        residual_box(level, k0, k1);
        sync();
      }
    }
    barrier.wait();  // thread 0 may have run the small levels alone
    // Up: prolong, smooth black then red.
    for (int l = used_levels - 2; l >= 1; --l) {
      MultigridLevel& level = levels[std::size_t(l)];
      const bool serial = level.dims.size() < kSerialCells;
      if (!(serial && t != 0)) {
        const int parts_here = serial ? 1 : parts;
        const Span planes = split(std::size_t(level.dims.nz), serial ? 0 : t, parts_here);
        const int k0 = int(planes.begin), k1 = int(planes.end);
        prolong_box(levels[std::size_t(l) + 1], level, k0, k1);
        if (!serial) barrier.wait();
        smooth_box(level, 1, k0, k1);
        if (!serial) barrier.wait();
        smooth_box(level, 0, k0, k1);
      }
      barrier.wait();
    }
    const double* coarse = levels[1].x.data();
    for (std::size_t n = own.begin; n < own.end; ++n) z[n] += coarse[parent[n]];
    barrier.wait();
  }
  sweep_top(1);
  sweep_top(0);
}

}  // namespace flipcore
