#include "tests/bench/bench_rays.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "mesh/mesh_reader.h"

namespace mortar::bench {


absl::StatusOr<mesh::MeshData> ReadMesh(const std::string& path) {
  absl::StatusOr<mesh::MeshFile> file = mesh::MeshFile::Open(path);
  if (!file.ok()) return file.status();
  mesh::MeshData mesh;
  mesh.xyz.resize(3 * file->header().vertex_count);
  mesh.facets.resize(3 * file->header().facet_count);
  if (absl::Status st = file->ReadVertices(0, file->header().vertex_count, mesh.xyz.data());
      !st.ok()) {
    return st;
  }
  if (absl::Status st = file->ReadFacets(0, file->header().facet_count, mesh.facets.data());
      !st.ok()) {
    return st;
  }
  return mesh;
}

// A pinhole camera `distance` metres from the bounds' centre, 40 degrees above the horizon at
// azimuth 30 degrees, looking at the centre; side x side pixels in scanline order, unit directions.
std::vector<Ray> CameraRays(const std::array<double, 6>& b, size_t count, double distance) {
  const size_t side = std::max<size_t>(1, static_cast<size_t>(std::sqrt(double(count))));
  const double c[3] = {0.5 * (b[0] + b[3]), 0.5 * (b[1] + b[4]), 0.5 * (b[2] + b[5])};
  const double el = 40 * M_PI / 180, az = 30 * M_PI / 180;
  const double back[3] = {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
  const double eye[3] = {c[0] + distance * back[0], c[1] + distance * back[1],
                         c[2] + distance * back[2]};
  const double fwd[3] = {-back[0], -back[1], -back[2]};
  const double right[3] = {-std::sin(az), std::cos(az), 0};  // fwd x up, normalised
  const double up[3] = {right[1] * fwd[2] - right[2] * fwd[1],
                        right[2] * fwd[0] - right[0] * fwd[2],
                        right[0] * fwd[1] - right[1] * fwd[0]};
  // A field of view about as wide as the landscape (the corners are cut off), so that most
  // pixels see terrain or vegetation rather than sky.
  const double half = 0.5 * std::max(b[3] - b[0], b[4] - b[1]);
  const double tan_half = 0.9 * half / distance;
  std::vector<Ray> rays;
  rays.reserve(count);
  for (size_t j = 0; rays.size() < count; ++j) {
    for (size_t i = 0; i < side && rays.size() < count; ++i) {
      const double sx = (2 * (i + 0.5) / side - 1) * tan_half;
      const double sy = (1 - 2 * ((j % side) + 0.5) / side) * tan_half;
      double d[3], len = 0;
      for (int k = 0; k < 3; ++k) {
        d[k] = fwd[k] + sx * right[k] + sy * up[k];
        len += d[k] * d[k];
      }
      len = std::sqrt(len);
      Ray r;
      for (int k = 0; k < 3; ++k) {
        r.origin[k] = eye[k];
        r.dir[k] = static_cast<float>(d[k] / len);
      }
      rays.push_back(r);
    }
  }
  return rays;
}

CameraSpec FrameCamera(const std::array<double, 6>& b, size_t count, double distance) {
  const uint32_t side = std::max<uint32_t>(1, static_cast<uint32_t>(std::sqrt(double(count))));
  const double c[3] = {0.5 * (b[0] + b[3]), 0.5 * (b[1] + b[4]), 0.5 * (b[2] + b[5])};
  const double el = 40 * M_PI / 180, az = 30 * M_PI / 180;
  CameraSpec spec;
  spec.eye = {c[0] + distance * std::cos(el) * std::cos(az),
              c[1] + distance * std::cos(el) * std::sin(az), c[2] + distance * std::sin(el)};
  spec.look_at = {c[0], c[1], c[2]};
  spec.up = {0, 0, 1};
  const double half = 0.5 * std::max(b[3] - b[0], b[4] - b[1]);
  spec.fov_degrees = 2 * std::atan(0.9 * half / distance) * 180 / M_PI;
  spec.width = spec.height = side;
  return spec;
}

// From the centroids of random facets, lifted 1 mm along the facet's normal (turned to face up),
// in cosine-weighted directions about that normal: the rays a radiative-transfer solver sends.
std::vector<Ray> HemisphereRays(const mesh::MeshData& mesh, size_t count, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  std::vector<Ray> rays;
  rays.reserve(count);
  while (rays.size() < count) {
    const uint64_t f = rng() % mesh.facet_count();
    const double* p[3];
    for (int k = 0; k < 3; ++k) p[k] = &mesh.xyz[3 * mesh.facets[3 * f + k]];
    const double e1[3] = {p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]};
    const double e2[3] = {p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]};
    double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                   e1[0] * e2[1] - e1[1] * e2[0]};
    const double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (!(len > 0)) continue;  // degenerate facet: no normal
    const double s = n[2] < 0 ? -1 / len : 1 / len;
    for (double& x : n) x *= s;
    // An orthonormal frame (t, b, n) about the normal.
    const double a[3] = {std::abs(n[0]) < 0.9 ? 1.0 : 0.0, std::abs(n[0]) < 0.9 ? 0.0 : 1.0, 0};
    double t[3] = {a[1] * n[2] - a[2] * n[1], a[2] * n[0] - a[0] * n[2], a[0] * n[1] - a[1] * n[0]};
    const double tl = std::sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]);
    for (double& x : t) x /= tl;
    const double bt[3] = {n[1] * t[2] - n[2] * t[1], n[2] * t[0] - n[0] * t[2],
                          n[0] * t[1] - n[1] * t[0]};
    const double u1 = unit(rng), phi = 2 * M_PI * unit(rng), sr = std::sqrt(u1);
    const double lx = sr * std::cos(phi), ly = sr * std::sin(phi), lz = std::sqrt(1 - u1);
    Ray r;
    for (int k = 0; k < 3; ++k) {
      r.origin[k] = (p[0][k] + p[1][k] + p[2][k]) / 3 + 1e-3 * n[k];
      r.dir[k] = static_cast<float>(lx * t[k] + ly * bt[k] + lz * n[k]);
    }
    rays.push_back(r);
  }
  return rays;
}

}  // namespace mortar::bench
