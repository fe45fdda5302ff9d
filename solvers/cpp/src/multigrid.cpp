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
constexpr std::size_t kCoarsestUnknowns = 512;  // stop coarsening below this many unknowns
constexpr int kCoarsestSweeps = 8;              // symmetric red-black pairs on the coarsest level
// A level with fewer unknowns runs on thread 0 alone (a barrier costs more).
constexpr std::size_t kSerialUnknowns = 8192;

struct Span {
  std::size_t begin, end;
};
Span split(std::size_t n, int t, int parts) { return {n * t / parts, n * (t + 1) / parts}; }

Dims coarser(const Dims& d) { return {(d.nx + 1) / 2, (d.ny + 1) / 2, (d.nz + 1) / 2}; }

struct Ijk {
  int i, j, k;
};
Ijk decode(const Dims& d, std::size_t c) {
  return {int(c % std::size_t(d.nx)), int((c / std::size_t(d.nx)) % std::size_t(d.ny)),
          int(c / (std::size_t(d.nx) * std::size_t(d.ny)))};
}

// Room for every box cell, so that a growing fluid does not allocate in a step.
template <typename T>
void fit(std::vector<T>& v, std::size_t n, std::size_t room, T value) {
  v.reserve(room);
  v.assign(n, value);
}

void list_colours(MultigridLevel& l, std::size_t room) {
  for (std::vector<std::uint32_t>& list : l.colour) {
    list.reserve(room);
    list.clear();
  }
  for (std::size_t n = 0; n < l.cells.size(); ++n) {
    const Ijk p = decode(l.dims, l.cells[n]);
    l.colour[(p.i + p.j + p.k) & 1].push_back(std::uint32_t(n));
  }
}

// Labels, unknowns and the rediscretised operator of `coarse` from `fine`'s labels.
void build_coarse(const MultigridLevel& fine, MultigridLevel& coarse) {
  const Dims f = fine.dims, c = coarse.dims;
  const std::size_t room = c.size() + 1;
  fit(coarse.type, c.size(), c.size(), kInactive);
  for (std::size_t at = 0; at < f.size(); ++at) {
    const std::uint8_t child = fine.type[at];
    if (child == kInactive) continue;
    const Ijk p = decode(f, at);
    std::uint8_t& label = coarse.type[c.index(p.i / 2, p.j / 2, p.k / 2)];
    if (child == kDirichlet) label = kDirichlet;
    else if (label == kInactive) label = kUnknown;
  }
  coarse.cells.reserve(c.size());
  coarse.cells.clear();
  for (std::size_t at = 0; at < c.size(); ++at)
    if (coarse.type[at] == kUnknown) coarse.cells.push_back(std::uint32_t(at));
  const std::size_t m = coarse.cells.size();
  fit(coarse.compact, c.size(), c.size(), std::int32_t(m));
  for (std::size_t n = 0; n < m; ++n) coarse.compact[coarse.cells[n]] = std::int32_t(n);
  fit(coarse.neighbours, 6 * m, 6 * c.size(), std::int32_t(m));
  fit(coarse.diagonal, m + 1, room, 0.0);
  for (std::size_t n = 0; n < m; ++n) {
    const std::size_t at = coarse.cells[n];
    const Ijk p = decode(c, at);
    const int q[3] = {p.i, p.j, p.k}, size[3] = {c.nx, c.ny, c.nz};
    int count = 0;
    for (int a = 0; a < 3; ++a)
      for (int up = 0; up < 2; ++up) {
        if (up ? q[a] + 1 >= size[a] : q[a] == 0) continue;
        const std::size_t nb = up ? at + c.stride(a) : at - c.stride(a);
        if (coarse.type[nb] == kInactive) continue;
        ++count;
        coarse.neighbours[6 * n + 2 * a + up] = coarse.compact[nb];  // m unless an unknown
      }
    coarse.diagonal[n] = count;
  }
  list_colours(coarse, c.size());
  for (std::vector<double>* v : {&coarse.x, &coarse.b, &coarse.residual}) fit(*v, m + 1, room, 0.0);
}

// Parents of `fine`'s unknowns in `coarse` (its sentinel where the parent is Dirichlet).
void link_parents(MultigridLevel& fine, const MultigridLevel& coarse) {
  fit(fine.parent, fine.cells.size(), fine.dims.size(), std::int32_t(0));
  for (std::size_t n = 0; n < fine.cells.size(); ++n) {
    const Ijk p = decode(fine.dims, fine.cells[n]);
    fine.parent[n] = coarse.compact[coarse.dims.index(p.i / 2, p.j / 2, p.k / 2)];
  }
}

// The operator of one level: x, b by pointer (level 0 is the workspace's z and r).
struct Operator {
  const std::int32_t* neighbours;
  const double* diagonal;
  const double* b;
  double* x;
  double* residual;
  std::size_t unknowns;
  const std::vector<std::uint32_t>* colour;
};

double neighbour_sum(const Operator& o, std::size_t n) {
  const std::int32_t* k = o.neighbours + 6 * n;
  const double* x = o.x;
  return (x[k[0]] + x[k[1]]) + (x[k[2]] + x[k[3]]) + (x[k[4]] + x[k[5]]);
}

void smooth(const Operator& o, int colour, int t, int parts) {
  const std::vector<std::uint32_t>& list = o.colour[colour];
  const Span own = split(list.size(), t, parts);
  for (std::size_t q = own.begin; q < own.end; ++q) {
    const std::size_t n = list[q];
    o.x[n] = (o.b[n] + neighbour_sum(o, n)) / o.diagonal[n];
  }
}

void residual(const Operator& o, int t, int parts) {
  const Span own = split(o.unknowns, t, parts);
  for (std::size_t n = own.begin; n < own.end; ++n)
    o.residual[n] = o.b[n] - (o.diagonal[n] * o.x[n] - neighbour_sum(o, n));
}

// coarse b = kRestrictScale x the sum of the children's residuals; coarse x = 0.
void restrict_to(const MultigridLevel& fine, const double* fine_residual, MultigridLevel& coarse, int t, int parts) {
  const Dims f = fine.dims, c = coarse.dims;
  const std::int32_t* compact = fine.compact.data();
  const Span own = split(coarse.cells.size(), t, parts);
  for (std::size_t n = own.begin; n < own.end; ++n) {
    const Ijk p = decode(c, coarse.cells[n]);
    double sum = 0.0;
    for (int dk = 0; dk < 2 && 2 * p.k + dk < f.nz; ++dk)
      for (int dj = 0; dj < 2 && 2 * p.j + dj < f.ny; ++dj)
        for (int di = 0; di < 2 && 2 * p.i + di < f.nx; ++di)
          sum += fine_residual[compact[f.index(2 * p.i + di, 2 * p.j + dj, 2 * p.k + dk)]];
    coarse.b[n] = kRestrictScale * sum;
    coarse.x[n] = 0.0;
  }
}

void prolong(const MultigridLevel& fine, const Operator& o, const MultigridLevel& coarse, int t, int parts) {
  const Span own = split(o.unknowns, t, parts);
  const std::int32_t* parent = fine.parent.data();
  const double* xc = coarse.x.data();
  for (std::size_t n = own.begin; n < own.end; ++n) o.x[n] += xc[parent[n]];
}

}  // namespace

void Multigrid::build(const PoissonWorkspace& ws) {
  const Dims d = ws.dims;
  const std::size_t m = ws.cells.size();
  if (levels.empty()) levels.resize(1);
  MultigridLevel& top = levels[0];
  top.dims = d;
  fit(top.type, d.size(), d.size(), kInactive);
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
  top.cells.reserve(d.size());
  top.cells.assign(ws.cells.begin(), ws.cells.end());
  top.compact.assign(ws.compact.begin(), ws.compact.end());
  list_colours(top, d.size());
  fit(top.residual, m + 1, d.size() + 1, 0.0);
  used_levels = 1;
  while (levels[std::size_t(used_levels) - 1].cells.size() > kCoarsestUnknowns) {
    const Dims next = coarser(levels[std::size_t(used_levels) - 1].dims);
    if (next.size() == levels[std::size_t(used_levels) - 1].dims.size()) break;
    if (levels.size() <= std::size_t(used_levels)) levels.emplace_back();
    levels[std::size_t(used_levels)].dims = next;
    build_coarse(levels[std::size_t(used_levels) - 1], levels[std::size_t(used_levels)]);
    link_parents(levels[std::size_t(used_levels) - 1], levels[std::size_t(used_levels)]);
    ++used_levels;
  }
}

void Multigrid::apply(PoissonWorkspace& ws, int t, SpinBarrier& barrier) {
  const int parts = barrier.parts();
  auto op = [&](int l) {
    MultigridLevel& level = levels[std::size_t(l)];
    if (l == 0)
      return Operator{ws.neighbours.data(), ws.diagonal.data(), ws.r.data(), ws.z.data(),
                      level.residual.data(), ws.cells.size(), level.colour};
    return Operator{level.neighbours.data(), level.diagonal.data(), level.b.data(), level.x.data(),
                    level.residual.data(), level.cells.size(), level.colour};
  };
  // Each step on thread t's share, then a barrier; a small level on thread 0
  // alone, the others waiting at the barrier after the level.
  auto on_level = [&](int l, auto&& step) {
    const bool serial = op(l).unknowns < kSerialUnknowns;
    if (!serial) {
      step(t, parts);
      barrier.wait();
    } else if (t == 0) {
      step(0, 1);
    }
  };
  auto level_done = [&](int l) {
    if (op(l).unknowns < kSerialUnknowns) barrier.wait();
  };
  const Operator top = op(0);
  on_level(0, [&](int tt, int pp) {
    const Span own = split(top.unknowns, tt, pp);
    for (std::size_t n = own.begin; n < own.end; ++n) top.x[n] = 0.0;
  });
  for (int l = 0; l < used_levels; ++l) {  // down: smooth red then black, restrict
    const Operator o = op(l);
    if (l > 0) on_level(l, [&](int tt, int pp) { restrict_to(levels[std::size_t(l) - 1], op(l - 1).residual, levels[std::size_t(l)], tt, pp); });
    const int pairs = l + 1 == used_levels ? kCoarsestSweeps : 1;
    for (int p = 0; p < pairs; ++p) {
      on_level(l, [&](int tt, int pp) { smooth(o, 0, tt, pp); });
      on_level(l, [&](int tt, int pp) { smooth(o, 1, tt, pp); });
      if (l + 1 == used_levels) {  // the coarsest: symmetric pairs
        on_level(l, [&](int tt, int pp) { smooth(o, 1, tt, pp); });
        on_level(l, [&](int tt, int pp) { smooth(o, 0, tt, pp); });
      }
    }
    if (l + 1 < used_levels) on_level(l, [&](int tt, int pp) { residual(o, tt, pp); });
    level_done(l);
  }
  for (int l = used_levels - 2; l >= 0; --l) {  // up: prolong, smooth black then red
    const Operator o = op(l);
    on_level(l, [&](int tt, int pp) { prolong(levels[std::size_t(l)], o, levels[std::size_t(l) + 1], tt, pp); });
    on_level(l, [&](int tt, int pp) { smooth(o, 1, tt, pp); });
    on_level(l, [&](int tt, int pp) { smooth(o, 0, tt, pp); });
    level_done(l);
  }
}

}  // namespace flipcore
