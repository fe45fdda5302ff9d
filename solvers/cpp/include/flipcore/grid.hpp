#pragma once
// MAC grid layout: one flat-index formula for every array (x fastest), the
// staggering visible in each array's dims (u: nx+1 x ny x nz, and so on).
#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace flipcore {

enum CellType : std::uint8_t { kAir = 0, kFluid = 1, kSolid = 2 };

// Extent of one (cell- or face-centred) array and its flat index.
struct Dims {
  int nx = 0, ny = 0, nz = 0;
  std::size_t size() const { return std::size_t(nx) * ny * nz; }
  std::size_t index(int i, int j, int k) const {
    return std::size_t(i) + std::size_t(nx) * (std::size_t(j) + std::size_t(ny) * k);
  }
  int extent(int axis) const { return axis == 0 ? nx : (axis == 1 ? ny : nz); }
  // Flat-index distance between neighbours along `axis`.
  std::ptrdiff_t stride(int axis) const {
    return axis == 0 ? 1 : (axis == 1 ? std::ptrdiff_t(nx) : std::ptrdiff_t(nx) * ny);
  }
};

// Dims of the face array of component `axis` for a grid of `cells`.
inline Dims face_dims(const Dims& cells, int axis) {
  Dims d = cells;
  if (axis == 0) d.nx += 1;
  if (axis == 1) d.ny += 1;
  if (axis == 2) d.nz += 1;
  return d;
}

template <typename T>
struct Field {
  Dims dims;
  std::vector<T> data;
  Field() = default;
  explicit Field(const Dims& d, T value = T()) : dims(d), data(d.size(), value) {}
  T& at(int i, int j, int k) { return data[dims.index(i, j, k)]; }
  const T& at(int i, int j, int k) const { return data[dims.index(i, j, k)]; }
  T& operator[](std::size_t n) { return data[n]; }
  const T& operator[](std::size_t n) const { return data[n]; }
  std::size_t size() const { return data.size(); }
  bool empty() const { return data.empty(); }
  void fill(T value) { std::fill(data.begin(), data.end(), value); }
};

using FaceFields = std::array<Field<float>, 3>;

}  // namespace flipcore
