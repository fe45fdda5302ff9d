#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "stencil_batch.hpp"

namespace flipcore {
namespace {

// Sample points: inside, on every node and half node, on and beyond the walls,
// far outside and NaN (rk2 midpoints can leave the grid).
std::vector<float> sample_coordinates(int n, float h) {
  std::vector<float> x;
  for (int i = -4; i <= 2 * n + 4; ++i) x.push_back(0.5f * float(i) * h);
  for (float far : {-1e6f, -3.0f * h, 1e6f, std::numeric_limits<float>::infinity(),
                    -std::numeric_limits<float>::infinity(), std::numeric_limits<float>::quiet_NaN()})
    x.push_back(far);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> inside(-1.5f * h, (float(n) + 1.5f) * h);
  for (int i = 0; i < 400; ++i) x.push_back(inside(rng));
  while (x.size() % kBatch) x.push_back(0.25f * h);
  return x;
}

void expect_same(const Corners& a, const Corners& b) {
  EXPECT_EQ(a.base, b.base);
  EXPECT_EQ(a.dx, b.dx);
  EXPECT_EQ(a.dy, b.dy);
  EXPECT_EQ(a.dz, b.dz);
  // Bit-identical fractions (memcmp semantics: also NaN-free by construction).
  EXPECT_EQ(a.fx, b.fx);
  EXPECT_EQ(a.fy, b.fy);
  EXPECT_EQ(a.fz, b.fz);
}

// The batch gives every particle the corners and fractions of the
// one-particle path (make_stencil + corners) for each face component.
TEST(StencilBatch, FaceCornersEqualTheOneParticleStencil) {
  const Dims cells{7, 5, 6};
  const float h = 0.1f, inv_h = 1.0f / h;
  const std::vector<float> xs = sample_coordinates(7, h);
  std::mt19937 rng(5);
  std::vector<float> ys = xs, zs = xs;
  std::shuffle(ys.begin(), ys.end(), rng);
  std::shuffle(zs.begin(), zs.end(), rng);
  for (std::size_t begin = 0; begin < xs.size(); begin += kBatch) {
    const float* const axis[3] = {xs.data(), ys.data(), zs.data()};
    float x[3][kBatch];
    load_batch(axis, begin, kBatch, x);
    StencilBatch batch;
    make_stencil_batch(x, inv_h, cells, batch);
    for (int a = 0; a < 3; ++a) {
      const Dims faces = face_dims(cells, a);
      CornerBatch c;
      corner_batch(faces, batch, a, c);
      for (int q = 0; q < kBatch; ++q) {
        const float point[3] = {x[0][q], x[1][q], x[2][q]};
        const Stencil one = make_stencil(point, inv_h, cells);
        expect_same(c.at(q), corners(faces, one.along(a, 0), one.along(a, 1), one.along(a, 2)));
      }
    }
  }
}

// axis_batch equals axis_weight (the density splat's cell-centre weights).
TEST(StencilBatch, AxisBatchEqualsAxisWeight) {
  const float h = 0.05f, inv_h = 1.0f / h;
  const std::vector<float> xs = sample_coordinates(9, h);
  for (std::size_t begin = 0; begin < xs.size(); begin += kBatch) {
    AxisBatch w;
    axis_batch(xs.data() + begin, inv_h, 0.5f, 9, w);
    for (int q = 0; q < kBatch; ++q) {
      const AxisWeight one = axis_weight(xs[begin + q] * inv_h, 0.5f, 9);
      EXPECT_EQ(w.lo[q], one.i0);
      EXPECT_EQ(w.lo[q] + w.step[q], one.i1);
      EXPECT_EQ(w.f[q], one.f);
    }
  }
}

// Arrays above 2^24 entries take the integer index path: same corners.
TEST(StencilBatch, LargeArraysGiveTheSameFlatIndices) {
  const Dims big{4100, 4099, 3};  // 50 M entries: index arithmetic only, nothing allocated
  ASSERT_GT(big.size(), std::size_t(1) << 24);
  AxisBatch w[3];
  for (int q = 0; q < kBatch; ++q) {
    const int node[3] = {4099 - 37 * q, 4098 - 511 * q, q % 3};
    for (int a = 0; a < 3; ++a) {
      w[a].lo[q] = node[a];
      w[a].step[q] = (q + a) % 2 && node[a] + 1 < big.extent(a) ? 1 : 0;
      w[a].f[q] = 0.125f * float(q);
    }
  }
  CornerBatch c;
  corner_batch(big, w[0], w[1], w[2], c);
  for (int q = 0; q < kBatch; ++q) {
    AxisWeight one[3];
    for (int a = 0; a < 3; ++a) one[a] = {w[a].lo[q], w[a].lo[q] + w[a].step[q], w[a].f[q]};
    expect_same(c.at(q), corners(big, one[0], one[1], one[2]));
  }
}

// A partial batch repeats its first particle in the unused lanes.
TEST(StencilBatch, PartialBatchFillsTheTailWithTheFirstParticle) {
  const std::vector<float> v = {1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 6.0f, 7.0f, 8.0f, 9.0f, 10.0f};
  const float* const axis[3] = {v.data(), v.data(), v.data()};
  float x[3][kBatch];
  load_batch(axis, 7, 3, x);
  EXPECT_EQ(x[1][0], 8.0f);
  EXPECT_EQ(x[1][2], 10.0f);
  for (int q = 3; q < kBatch; ++q) EXPECT_EQ(x[2][q], 8.0f);
}

// sample_faces (lane-parallel lerps) gives every point the one-particle
// gather of each face component bit for bit, at the points of
// sample_coordinates (walls, far outside, NaN).
TEST(StencilBatch, SampleFacesEqualsTheOneParticleGather) {
  const Dims cells{7, 5, 6};
  const float h = 0.1f, inv_h = 1.0f / h;
  FaceFields g;
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> value(-2.0f, 2.0f);
  for (int a = 0; a < 3; ++a) {
    g[a].dims = face_dims(cells, a);
    g[a].data.resize(g[a].dims.size());
    for (float& v : g[a].data) v = value(rng);
  }
  const std::vector<float> xs = sample_coordinates(7, h);
  std::vector<float> ys = xs, zs = xs;
  std::shuffle(ys.begin(), ys.end(), rng);
  std::shuffle(zs.begin(), zs.end(), rng);
  int compared = 0;
  for (std::size_t begin = 0; begin < xs.size(); begin += kBatch) {
    const float* const axis[3] = {xs.data(), ys.data(), zs.data()};
    float x[3][kBatch], out[3][kBatch];
    load_batch(axis, begin, kBatch, x);
    sample_faces(g, inv_h, cells, x, out);
    for (int q = 0; q < kBatch; ++q) {
      const float point[3] = {x[0][q], x[1][q], x[2][q]};
      const Stencil one = make_stencil(point, inv_h, cells);
      for (int a = 0; a < 3; ++a) {
        const Corners c = corners(g[a].dims, one.along(a, 0), one.along(a, 1), one.along(a, 2));
        EXPECT_EQ(out[a][q], gather(g[a].data.data(), c)) << "point " << begin + q << " component " << a;
        ++compared;
      }
    }
  }
  EXPECT_GT(compared, 1000);
}

}  // namespace
}  // namespace flipcore
