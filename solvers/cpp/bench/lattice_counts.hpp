// Rows per axis of a box's seeding lattice: the rule of harness/flipbench/lattice.py
// (its docstring says why), so the native benchmark seeds the harness's particle
// count. Keep the two in step: tests/test_seeding.py runs flipcore_bench and
// compares its count with the harness's.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <tuple>
#include <vector>

namespace lattice {

constexpr double kMaxStepRatio = 2.0;  // the 4-per-cell lattice needs 2: steps h and h/2
constexpr double kCountSlack = 1e-3;   // a count within 0.1 % of the target of the best one: a near-tie
constexpr double kRippleSlack = 0.01;  // so is a rest ripple within 1 % of the least
constexpr double kEps = 1e-9;

using Counts = std::array<long, 3>;
using Extent = std::array<double, 3>;

// Largest |rho / mean - 1| of rows `step` cells apart at the cell centres: step^2 f (1 - f).
inline double rest_ripple(double step) {
  const double rows = 1.0 / step;
  const double f = rows - std::floor(rows);
  return step * step * f * (1.0 - f);
}

// Scores on a 1e-9 grid, so ties do not hang on round-off (as the Python rule).
inline std::int64_t quantised(double value) { return std::int64_t(std::floor(value * 1e9 + 0.5)); }

inline double step_ratio(const Extent& extent, const long* counts, int axes) {
  double lo = std::numeric_limits<double>::infinity(), hi = 0.0;
  for (int a = 0; a < axes; ++a)
    if (counts[a] > 1) {
      const double s = extent[a] / double(counts[a]);
      lo = std::min(lo, s);
      hi = std::max(hi, s);
    }
  return hi > 0.0 ? hi / lo : 1.0;
}

inline double ripple(const Extent& extent, const Counts& c) {
  double r = 1.0;
  for (int a = 0; a < 3; ++a)
    if (c[a] > 1) r *= 1.0 + rest_ripple(extent[a] / double(c[a]));
  return r - 1.0;
}

inline double count_error(const Counts& c, double target) { return std::fabs(double(c[0] * c[1] * c[2]) - target); }

// Rows along x, y, z for a box `extent` cells wide at `per_cell` particles per cell; `cap`
// the longest step in cells (1, or the ideal spacing where per_cell < 1).
inline Counts counts(const Extent& extent, double per_cell, double cap) {
  const double target = per_cell * extent[0] * extent[1] * extent[2];
  // Rows per axis: no step above `cap`, at most kMaxStepRatio^(2/3) times the ideal rows, no
  // lower bound but one row (an axis forced to more rows leaves the others fewer).
  long lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    const double ideal = extent[a] * std::pow(per_cell, 1.0 / 3.0);
    lo[a] = std::max(1L, long(std::ceil(extent[a] / cap - kEps)));
    hi[a] = std::max(lo[a], long(std::ceil(ideal * 1.01 * std::pow(kMaxStepRatio, 2.0 / 3.0))));
  }
  auto candidates = [&](double slack, double max_ratio) {
    std::vector<Counts> out;
    for (long nx = lo[0]; nx <= hi[0]; ++nx)
      for (long ny = lo[1]; ny <= hi[1]; ++ny) {
        const long pair[2] = {nx, ny};
        if (step_ratio(extent, pair, 2) > max_ratio) continue;
        const double area = double(nx * ny);
        const long low = std::min(hi[2], std::max(lo[2], long(std::floor((target - slack) / area))));
        const long high = std::min(hi[2], std::max(lo[2], long(std::ceil((target + slack) / area))));
        for (long nz = low; nz <= high; ++nz) {
          const Counts c = {nx, ny, nz};
          if (step_ratio(extent, c.data(), 3) <= max_ratio) out.push_back(c);
        }
      }
    return out;
  };
  double max_ratio = kMaxStepRatio * (1.0 + kEps);
  std::vector<Counts> all = candidates(0.0, max_ratio);
  if (all.empty()) {  // a box too thin for the bound: no bound
    max_ratio = std::numeric_limits<double>::infinity();
    all = candidates(0.0, max_ratio);
  }
  double best = std::numeric_limits<double>::infinity();
  for (const Counts& c : all) best = std::min(best, count_error(c, target));
  const double slack = best + kCountSlack * target;
  std::vector<Counts> near;
  for (const Counts& c : candidates(slack, max_ratio))
    if (count_error(c, target) <= slack) near.push_back(c);
  std::int64_t least_ripple = std::numeric_limits<std::int64_t>::max();
  for (const Counts& c : near) least_ripple = std::min(least_ripple, quantised(ripple(extent, c)));
  using Key = std::tuple<std::int64_t, std::int64_t, std::int64_t, long, long, long>;
  Key chosen{std::numeric_limits<std::int64_t>::max(), 0, 0, 0, 0, 0};
  for (const Counts& c : near) {
    const std::int64_t r = quantised(ripple(extent, c));
    if (r > least_ripple + quantised(kRippleSlack)) continue;
    const Key key{quantised(step_ratio(extent, c.data(), 3)), r, quantised(count_error(c, target)), c[0], c[1], c[2]};
    chosen = std::min(chosen, key);
  }
  return {std::get<3>(chosen), std::get<4>(chosen), std::get<5>(chosen)};
}

}  // namespace lattice
