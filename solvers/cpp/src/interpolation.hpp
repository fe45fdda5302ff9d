#pragma once
// The one weight definition of docs/method.md: g = x/h - o, i0 = floor(g),
// f = g - i0, nodes i0 and i0+1 clamped into the array (mirror at walls).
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
  int i1 = i0 + 1;
  i0 = i0 < 0 ? 0 : (i0 >= nodes ? nodes - 1 : i0);
  i1 = i1 < 0 ? 0 : (i1 >= nodes ? nodes - 1 : i1);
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

inline Stencil make_stencil(const float x[3], float inv_h, const Dims& cells) {
  Stencil s;
  for (int a = 0; a < 3; ++a) {
    const float g = x[a] * inv_h;
    s.centre[a] = axis_weight(g, 0.5f, cells.extent(a));
    s.normal[a] = axis_weight(g, 0.0f, cells.extent(a) + 1);
  }
  return s;
}

// The eight corner offsets of a trilinear stencil in one array.
struct Corners {
  std::size_t x0, x1, y0, y1, z0, z1;
  float fx, fy, fz;
};

inline Corners corners(const Dims& d, const AxisWeight& wx, const AxisWeight& wy,
                       const AxisWeight& wz) {
  const std::size_t row = std::size_t(d.nx), plane = std::size_t(d.nx) * d.ny;
  return {std::size_t(wx.i0),         std::size_t(wx.i1),         row * wy.i0, row * wy.i1,
          plane * wz.i0,              plane * wz.i1,              wx.f,        wy.f,
          wz.f};
}

inline float lerp(float a, float b, float f) { return a + f * (b - a); }

// Trilinear sample; a constant field is reproduced exactly (nested lerps).
inline float gather(const float* data, const Corners& c) {
  const float c00 = lerp(data[c.x0 + c.y0 + c.z0], data[c.x1 + c.y0 + c.z0], c.fx);
  const float c10 = lerp(data[c.x0 + c.y1 + c.z0], data[c.x1 + c.y1 + c.z0], c.fx);
  const float c01 = lerp(data[c.x0 + c.y0 + c.z1], data[c.x1 + c.y0 + c.z1], c.fx);
  const float c11 = lerp(data[c.x0 + c.y1 + c.z1], data[c.x1 + c.y1 + c.z1], c.fx);
  return lerp(lerp(c00, c10, c.fy), lerp(c01, c11, c.fy), c.fz);
}

// Trilinear sample of (a - b), for the FLIP increment.
inline float gather_difference(const float* a, const float* b, const Corners& c) {
  auto d = [&](std::size_t n) { return a[n] - b[n]; };
  const float c00 = lerp(d(c.x0 + c.y0 + c.z0), d(c.x1 + c.y0 + c.z0), c.fx);
  const float c10 = lerp(d(c.x0 + c.y1 + c.z0), d(c.x1 + c.y1 + c.z0), c.fx);
  const float c01 = lerp(d(c.x0 + c.y0 + c.z1), d(c.x1 + c.y0 + c.z1), c.fx);
  const float c11 = lerp(d(c.x0 + c.y1 + c.z1), d(c.x1 + c.y1 + c.z1), c.fx);
  return lerp(lerp(c00, c10, c.fy), lerp(c01, c11, c.fy), c.fz);
}

// Exact gradient of the trilinear interpolant (APIC's C row), per metre.
inline void gather_gradient(const float* data, const Corners& c, float inv_h, float out[3]) {
  const float v000 = data[c.x0 + c.y0 + c.z0], v100 = data[c.x1 + c.y0 + c.z0];
  const float v010 = data[c.x0 + c.y1 + c.z0], v110 = data[c.x1 + c.y1 + c.z0];
  const float v001 = data[c.x0 + c.y0 + c.z1], v101 = data[c.x1 + c.y0 + c.z1];
  const float v011 = data[c.x0 + c.y1 + c.z1], v111 = data[c.x1 + c.y1 + c.z1];
  const float gy0 = 1.0f - c.fy, gz0 = 1.0f - c.fz, gx0 = 1.0f - c.fx;
  out[0] = inv_h * (gz0 * (gy0 * (v100 - v000) + c.fy * (v110 - v010)) +
                    c.fz * (gy0 * (v101 - v001) + c.fy * (v111 - v011)));
  out[1] = inv_h * (gz0 * (gx0 * (v010 - v000) + c.fx * (v110 - v100)) +
                    c.fz * (gx0 * (v011 - v001) + c.fx * (v111 - v101)));
  out[2] = inv_h * (gy0 * (gx0 * (v001 - v000) + c.fx * (v101 - v100)) +
                    c.fy * (gx0 * (v011 - v010) + c.fx * (v111 - v110)));
}

// The eight trilinear weights in corner order (x fastest, then y, then z).
inline void corner_weights(const Corners& c, double w[8]) {
  const double wx[2] = {1.0 - c.fx, c.fx}, wy[2] = {1.0 - c.fy, c.fy}, wz[2] = {1.0 - c.fz, c.fz};
  for (int n = 0; n < 8; ++n) w[n] = wx[n & 1] * wy[(n >> 1) & 1] * wz[n >> 2];
}

inline std::size_t corner_index(const Corners& c, int n) {
  return ((n & 1) ? c.x1 : c.x0) + (((n >> 1) & 1) ? c.y1 : c.y0) + ((n >> 2) ? c.z1 : c.z0);
}

}  // namespace flipcore
