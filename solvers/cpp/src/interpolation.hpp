#pragma once
// The one weight definition of docs/method.md: g = x/h - o, i0 = floor(g),
// f = g - i0, nodes i0 and i0+1 clamped into the array (mirror at walls).
#include <algorithm>
#include <cmath>
#include <cstddef>

#include "flipcore/grid.hpp"

namespace flipcore {

struct AxisWeight {
  int i0, i1;  // clamped node indices
  float f;     // weight of i1; i0 gets 1 - f
};

inline AxisWeight axis_weight(float x_over_h, float offset, int nodes) {
  float g = x_over_h - offset;
  // Far outside (or NaN) both nodes clamp to the same end; bound g so the
  // integer conversion below is always defined.
  if (!(g >= -1.0f)) g = -1.0f;
  if (g > float(nodes)) g = float(nodes);
  // floor(g) for g >= -1 by truncation: std::floor is a libm call without SSE4.1.
  int i0 = static_cast<int>(g + 1.0f) - 1;
  const float f = g - float(i0);
  // i0 lies in [-1, nodes] and i1 = i0 + 1 in [0, nodes + 1]: three one-sided clamps.
  const int i1 = std::min(i0 + 1, nodes - 1);
  i0 = std::min(std::max(i0, 0), nodes - 1);
  return {i0, i1, f};
}

// Weights of one sample point against the cell centres and the faces of each axis.
struct Stencil {
  AxisWeight centre[3];  // offset 0.5 on every axis
  AxisWeight normal[3];  // offset 0 along the face normal
  const AxisWeight& along(int component, int axis) const {
    return axis == component ? normal[axis] : centre[axis];
  }
};

// Both weights of one axis with n cells, bounding g once: the faces (offset 0,
// nodes 0..n) exactly as axis_weight(g, 0, n + 1), and the cell centres (offset
// 0.5, nodes 0..n-1) exactly as axis_weight(g, 0.5, n) wherever g lies within
// half a cell of the grid. Further out both centre nodes clamp to one end, as
// there, and the fraction has no effect. Branch-free: a data-dependent branch
// on the fraction is mispredicted half the time.
inline void face_and_centre_weights(float g, int n, AxisWeight& normal, AxisWeight& centre) {
  if (!(g >= -1.0f)) g = -1.0f;
  if (g > float(n + 1)) g = float(n + 1);
  const int i0 = static_cast<int>(g + 1.0f) - 1;  // floor for g >= -1 (see axis_weight)
  normal = {std::min(std::max(i0, 0), n), std::min(i0 + 1, n), g - float(i0)};
  // axis_weight's floor of g - 0.5: (g - 0.5) + 1 rounds as g + 0.5 does.
  const int c0 = static_cast<int>(g + 0.5f) - 1;
  centre = {std::min(std::max(c0, 0), n - 1), std::min(std::max(c0 + 1, 0), n - 1), (g - 0.5f) - float(c0)};
}

inline Stencil make_stencil(const float x[3], float inv_h, const Dims& cells) {
  Stencil s;
  #pragma GCC unroll 3  // three axes: unrolled, so the weights stay in registers
  for (int a = 0; a < 3; ++a) face_and_centre_weights(x[a] * inv_h, cells.extent(a), s.normal[a], s.centre[a]);
  return s;
}

// A trilinear stencil in one array: the lower corner's flat index and the step
// to the upper node along each axis (0 where both nodes clamp to one).
struct Corners {
  std::size_t base, dx, dy, dz;
  float fx, fy, fz;
};

inline Corners corners(const Dims& d, const AxisWeight& wx, const AxisWeight& wy, const AxisWeight& wz) {
  const std::size_t row = std::size_t(d.nx), plane = row * std::size_t(d.ny);
  return {std::size_t(wx.i0) + row * std::size_t(wy.i0) + plane * std::size_t(wz.i0),
          std::size_t(wx.i1 - wx.i0), row * std::size_t(wy.i1 - wy.i0), plane * std::size_t(wz.i1 - wz.i0),
          wx.f, wy.f, wz.f};
}

inline float lerp(float a, float b, float f) { return a + f * (b - a); }

// The eight node values, x fastest, then y, then z.
struct CornerValues {
  float v[8];
};

inline CornerValues load_corners(const float* data, const Corners& c) {
  const float* p = data + c.base;
  return {{p[0], p[c.dx], p[c.dy], p[c.dx + c.dy], p[c.dz], p[c.dx + c.dz], p[c.dy + c.dz], p[c.dx + c.dy + c.dz]}};
}

inline float interpolate(const CornerValues& n, const Corners& c) {
  const float c00 = lerp(n.v[0], n.v[1], c.fx), c10 = lerp(n.v[2], n.v[3], c.fx);
  const float c01 = lerp(n.v[4], n.v[5], c.fx), c11 = lerp(n.v[6], n.v[7], c.fx);
  return lerp(lerp(c00, c10, c.fy), lerp(c01, c11, c.fy), c.fz);
}

// Trilinear sample; a constant field is reproduced exactly (nested lerps).
inline float gather(const float* data, const Corners& c) { return interpolate(load_corners(data, c), c); }

// Exact gradient of the trilinear interpolant (APIC's C row), per metre.
inline void interpolant_gradient(const CornerValues& n, const Corners& c, float inv_h, float out[3]) {
  const float* v = n.v;
  const float gx0 = 1.0f - c.fx, gy0 = 1.0f - c.fy, gz0 = 1.0f - c.fz;
  out[0] = inv_h * (gz0 * (gy0 * (v[1] - v[0]) + c.fy * (v[3] - v[2])) +
                    c.fz * (gy0 * (v[5] - v[4]) + c.fy * (v[7] - v[6])));
  out[1] = inv_h * (gz0 * (gx0 * (v[2] - v[0]) + c.fx * (v[3] - v[1])) +
                    c.fz * (gx0 * (v[6] - v[4]) + c.fx * (v[7] - v[5])));
  out[2] = inv_h * (gy0 * (gx0 * (v[4] - v[0]) + c.fx * (v[5] - v[1])) +
                    c.fy * (gx0 * (v[6] - v[2]) + c.fx * (v[7] - v[3])));
}

// Offsets of the eight nodes from c.base, in corner order.
inline void corner_offsets(const Corners& c, std::size_t out[8]) {
  out[0] = 0;
  out[1] = c.dx;
  out[2] = c.dy;
  out[3] = c.dx + c.dy;
  out[4] = c.dz;
  out[5] = c.dx + c.dz;
  out[6] = c.dy + c.dz;
  out[7] = c.dx + c.dy + c.dz;
}

// The eight trilinear weights in corner order, float64 for the accumulation.
inline void corner_weights(const Corners& c, double w[8]) {
  const double wx0 = 1.0 - double(c.fx), wx1 = c.fx;
  const double wy0 = 1.0 - double(c.fy), wy1 = c.fy, wz0 = 1.0 - double(c.fz), wz1 = c.fz;
  const double yz[4] = {wy0 * wz0, wy1 * wz0, wy0 * wz1, wy1 * wz1};
  for (int n = 0; n < 4; ++n) {
    w[2 * n] = wx0 * yz[n];
    w[2 * n + 1] = wx1 * yz[n];
  }
}

}  // namespace flipcore
