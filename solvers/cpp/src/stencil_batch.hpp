#pragma once
// The trilinear stencils of kBatch particles at once. The per-particle stages
// spend most of their instructions on the weights and node indices (bound,
// floor, clamp, flat index) rather than on the node loads; computed one
// particle at a time that work is scalar. Here each quantity is one small
// array over the batch and each loop runs over the batch, which GCC
// vectorises (SSE2 at the default x86-64 target: four lanes). The operations
// are those of face_and_centre_weights / axis_weight / corners in
// interpolation.hpp, in the same order, so every index and fraction equals the
// one-particle value bit for bit (tests/stencil_batch_test.cpp). The node
// loads and adds that follow stay per particle, in particle order.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "dispatch.hpp"
#include "interpolation.hpp"

namespace flipcore {

constexpr int kBatch = 8;

// One axis for a batch: lower node (clamped), step to the upper node (0 where
// both clamp to one end, else 1) and the upper node's weight.
struct AxisBatch {
  alignas(32) std::int32_t lo[kBatch];
  alignas(32) std::int32_t step[kBatch];
  alignas(32) float f[kBatch];
};

// face_and_centre_weights for kBatch points x (x_over_h = x * inv_h).
inline void face_and_centre_batch(const float* x, float inv_h, int n, AxisBatch& normal, AxisBatch& centre) {
  const float top = float(n + 1);
  for (int q = 0; q < kBatch; ++q) {
    float g = x[q] * inv_h;
    g = g >= -1.0f ? g : -1.0f;  // also NaN -> -1, as !(g >= -1) does
    g = g > top ? top : g;
    const int i0 = static_cast<int>(g + 1.0f) - 1;
    const int lo = std::min(std::max(i0, 0), n);
    normal.lo[q] = lo;
    normal.step[q] = std::min(i0 + 1, n) - lo;
    normal.f[q] = g - float(i0);
    const int c0 = static_cast<int>(g + 0.5f) - 1;
    const int c_lo = std::min(std::max(c0, 0), n - 1);
    centre.lo[q] = c_lo;
    centre.step[q] = std::min(std::max(c0 + 1, 0), n - 1) - c_lo;
    centre.f[q] = (g - 0.5f) - float(c0);
  }
}

// axis_weight(x * inv_h, offset, nodes) for kBatch points.
inline void axis_batch(const float* x, float inv_h, float offset, int nodes, AxisBatch& w) {
  const float top = float(nodes);
  for (int q = 0; q < kBatch; ++q) {
    float g = x[q] * inv_h - offset;
    g = g >= -1.0f ? g : -1.0f;
    g = g > top ? top : g;
    const int i0 = static_cast<int>(g + 1.0f) - 1;
    const int lo = std::min(std::max(i0, 0), nodes - 1);
    w.lo[q] = lo;
    w.step[q] = std::min(i0 + 1, nodes - 1) - lo;
    w.f[q] = g - float(i0);
  }
}

// The Stencil of every point of a batch; x[a] holds the batch's coordinates on axis a.
struct StencilBatch {
  AxisBatch centre[3];
  AxisBatch normal[3];
  const AxisBatch& along(int component, int axis) const { return axis == component ? normal[axis] : centre[axis]; }
};

inline void make_stencil_batch(const float (&x)[3][kBatch], float inv_h, const Dims& cells, StencilBatch& s) {
  for (int a = 0; a < 3; ++a) face_and_centre_batch(x[a], inv_h, cells.extent(a), s.normal[a], s.centre[a]);
}

// Corners of a batch in one array. Flat indices are int32: 2^31 faces of one
// component would need far more memory than the solver's ~90 B per cell of
// Poisson workspace alone leaves on any machine it runs on.
struct CornerBatch {
  alignas(32) std::int32_t base[kBatch];
  alignas(32) std::int32_t dx[kBatch];
  alignas(32) std::int32_t dy[kBatch];
  alignas(32) std::int32_t dz[kBatch];
  const float *fx, *fy, *fz;  // the AxisBatch fractions (which must outlive this)

  Corners at(int q) const {
    return {std::size_t(base[q]), std::size_t(dx[q]), std::size_t(dy[q]), std::size_t(dz[q]), fx[q], fy[q], fz[q]};
  }
};

// Below 2^24 entries every flat index is exact in float32, and the index
// arithmetic runs on float lanes (SSE2 has no 32-bit integer multiply, so the
// integer form is left scalar); larger arrays take the integer form. Both
// give the same integers. The steps are 0 or 1, so a mask selects the stride.
inline void corner_batch(const Dims& d, const AxisBatch& wx, const AxisBatch& wy, const AxisBatch& wz,
                         CornerBatch& c) {
  const std::int32_t row = d.nx, plane = d.nx * d.ny;
  if (d.size() <= (std::size_t(1) << 24)) {
    const float frow = float(d.nx), fny = float(d.ny);
    for (int q = 0; q < kBatch; ++q)
      c.base[q] = std::int32_t(float(wx.lo[q]) + frow * (float(wy.lo[q]) + fny * float(wz.lo[q])));
  } else {
    for (int q = 0; q < kBatch; ++q)
      c.base[q] = wx.lo[q] + row * (wy.lo[q] + d.ny * wz.lo[q]);
  }
  for (int q = 0; q < kBatch; ++q) {
    c.dx[q] = wx.step[q];
    c.dy[q] = -wy.step[q] & row;
    c.dz[q] = -wz.step[q] & plane;
  }
  c.fx = wx.f;
  c.fy = wy.f;
  c.fz = wz.f;
}

// Component a's corners of a stencil batch on its face array `d`.
inline void corner_batch(const Dims& d, const StencilBatch& s, int a, CornerBatch& c) {
  corner_batch(d, s.along(a, 0), s.along(a, 1), s.along(a, 2), c);
}

// The trilinear samples of u at every lane of a corner batch, in the order of
// interpolate(), so out[q] equals gather(u, c.at(q)) bit for bit: each lane's
// eight nodes are loaded and lerped along x at once (scalar, lane by lane),
// then the y and z lerps run across the lanes (vector lanes). Storing the
// eight loaded nodes per lane and lerping all three axes across the lanes
// would take 24 scalar stores per particle (three components), each read
// back by a vector load; the four x-lerped edges halve the stores.
[[gnu::always_inline]] inline void gather_batch(const float* u, const CornerBatch& c, float* out) {
  alignas(32) float edge[4][kBatch];  // the x-lerped edges at (y, z) = (0,0), (1,0), (0,1), (1,1)
  for (int q = 0; q < kBatch; ++q) {
    const float* p = u + c.base[q];
    const std::ptrdiff_t dx = c.dx[q], dy = c.dy[q], dz = c.dz[q];
    const float fx = c.fx[q];
    edge[0][q] = lerp(p[0], p[dx], fx);
    edge[1][q] = lerp(p[dy], p[dx + dy], fx);
    edge[2][q] = lerp(p[dz], p[dx + dz], fx);
    edge[3][q] = lerp(p[dy + dz], p[dx + dy + dz], fx);
  }
  for (int q = 0; q < kBatch; ++q)
    out[q] = lerp(lerp(edge[0][q], edge[1][q], c.fy[q]), lerp(edge[2][q], edge[3][q], c.fy[q]), c.fz[q]);
}

// Trilinear samples of the three face components g at the kBatch points of a
// batch (a caller's unused tail lanes repeat one of its points, as load_batch
// fills them; every index is clamped to the grid anyway): out[a][q] equals the
// one-particle gather(g[a], corners(make_stencil(x_q))) bit for bit. Always
// inlined: its callers are FLIPBENCH_KERNELs, and GCC left it out of line,
// where it ran the plain x86-64 (SSE2) code in the AVX2 clones too.
[[gnu::always_inline]] inline void sample_faces(const FaceFields& g, float inv_h, const Dims& cells,
                                                const float (&x)[3][kBatch], float (&out)[3][kBatch]) {
  StencilBatch st;
  make_stencil_batch(x, inv_h, cells, st);
  #pragma GCC unroll 3  // the component selects its stencil axes: resolve it at compile time
  for (int a = 0; a < 3; ++a) {
    CornerBatch c;
    corner_batch(g[a].dims, st, a, c);
    gather_batch(g[a].data.data(), c, out[a]);
  }
}

// Copies the coordinates of particles [begin, begin + count) (count <= kBatch)
// into x; the unused tail repeats the first particle, so every lane holds a
// point inside the domain.
inline void load_batch(const float* const axis[3], std::size_t begin, int count, float (&x)[3][kBatch]) {
  for (int a = 0; a < 3; ++a) {
    const float* from = axis[a] + begin;
    if (count == kBatch) {
      std::memcpy(x[a], from, sizeof x[a]);
    } else {
      for (int q = 0; q < kBatch; ++q) x[a][q] = from[q < count ? q : 0];
    }
  }
}

// Calls body(begin, count) for consecutive batches covering [begin, end).
template <typename Body>
inline void for_each_batch(std::size_t begin, std::size_t end, Body&& body) {
  for (std::size_t b = begin; b < end; b += kBatch) body(b, int(std::min<std::size_t>(kBatch, end - b)));
}

}  // namespace flipcore
