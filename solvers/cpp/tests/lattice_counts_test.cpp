// The native benchmark's seeding rows (bench/lattice_counts.hpp, the harness's
// harness/flipbench/lattice.py rule): the counts the harness seeds for the same boxes
// (tests/test_seeding.py runs the bench binary against the harness too).
#include <gtest/gtest.h>

#include <cmath>

#include "../bench/lattice_counts.hpp"

namespace {

lattice::Counts rows(lattice::Extent extent, double per_cell) {
  return lattice::counts(extent, per_cell, std::max(1.0, 1.0 / std::cbrt(per_cell)));
}

TEST(LatticeCounts, TankAtFourPerCellHoldsItsTargetOnRowsThatDivideTheCell) {
  // rint(extent / spacing) gave 25 x 13 x 3 = 975 for 1024.
  const lattice::Counts n = rows({16, 8, 2}, 4);
  EXPECT_EQ(n, (lattice::Counts{16, 16, 4}));
}

TEST(LatticeCounts, CubeCountsKeepTheIsotropicLattice) {
  EXPECT_EQ(rows({16, 8, 2}, 8), (lattice::Counts{32, 16, 4}));
  EXPECT_EQ(rows({16, 8, 2}, 27), (lattice::Counts{48, 24, 6}));
  EXPECT_EQ(rows({16, 12, 20}, 8), (lattice::Counts{32, 24, 40}));  // dam_break_3d
}

TEST(LatticeCounts, DenseBlobHoldsItsTargetWithinATenthOfAPercent) {
  const double h = 0.25 / 25, per_cell = 14 * 4.39;
  const double e = 0.125 / h;
  const lattice::Counts n = rows({e, e, e}, per_cell);
  EXPECT_EQ(n, (lattice::Counts{49, 49, 50}));  // 49^3 = 117,649 before, for 120,039
  const double target = per_cell * e * e * e;
  EXPECT_LE(std::fabs(double(n[0] * n[1] * n[2]) - target), 1e-3 * target);
}

TEST(LatticeCounts, AnAxisForcedToOneRowLeavesTheOthersFewer) {
  EXPECT_EQ(rows({10, 10, 0.2}, 8), (lattice::Counts{10, 16, 1}));  // exactly 8 * 10 * 10 * 0.2 = 160
}

TEST(LatticeCounts, StepsStayWithinACellAndTwoToOneOfEachOther) {
  for (double per_cell : {1.0, 2.0, 3.0, 4.0, 6.5, 14.0, 24.0, 61.46}) {
    const lattice::Extent extent = {5, 2.5, 3};
    const lattice::Counts n = rows(extent, per_cell);
    double lo = 1e9, hi = 0;
    for (int a = 0; a < 3; ++a) {
      const double step = extent[a] / double(n[a]);
      EXPECT_LE(step, 1.0 + 1e-9) << per_cell;
      lo = std::min(lo, step);
      hi = std::max(hi, step);
    }
    EXPECT_LE(hi, lattice::kMaxStepRatio * (1 + 1e-9) * lo) << per_cell;
  }
}

TEST(LatticeCounts, RestRippleVanishesWhenWholeRowsFitACell) {
  EXPECT_DOUBLE_EQ(lattice::rest_ripple(1.0), 0.0);
  EXPECT_DOUBLE_EQ(lattice::rest_ripple(0.5), 0.0);
  EXPECT_NEAR(lattice::rest_ripple(std::cbrt(0.25)), 0.0962, 1e-4);  // the isotropic 4-per-cell step
}

}  // namespace
