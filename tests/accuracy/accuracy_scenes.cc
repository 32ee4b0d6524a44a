#include "tests/accuracy/accuracy_scenes.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <map>
#include <random>

#include "mesh/landscape.h"
#include "partition/morton.h"
#include "raycast/ray_box.h"
#include "raycast/triangle.h"
#include "tests/raycast/chunked_test_util.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast::accuracy {
namespace {

using testing::kUtm;

constexpr double kDegree = std::numbers::pi / 180;

bool Small(SceneSize size) { return size == SceneSize::kTest; }
size_t RandomRays(SceneSize size) { return Small(size) ? 20000 : 100000; }
size_t AimedRays(SceneSize size) { return Small(size) ? 8000 : 50000; }
// Facets per chunk: small in tests so that every scene has seams; the server's default at the
// benchmark's size.
uint64_t MinFacets(SceneSize size) { return Small(size) ? 4096 : 100000; }

class Random {
 public:
  explicit Random(uint64_t seed) : rng_(seed) {}
  double Unit() { return unit_(rng_); }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Unit(); }
  int Int(int lo, int hi_exclusive) {
    return std::min(hi_exclusive - 1, lo + static_cast<int>((hi_exclusive - lo) * Unit()));
  }

 private:
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> unit_{0.0, 1.0};
};

// A ray through `target` with unit direction `dir` scaled to `length`, starting `distance`
// units of length back: the f32 direction is fixed first and the origin computed from it in f64,
// so that the ray passes through the target to f64 rounding.
Ray Aim(const double* target, const double* dir, double distance, double length = 1.0) {
  Ray r;
  for (int a = 0; a < 3; ++a) r.dir[a] = static_cast<float>(dir[a] * length);
  const double back = distance / length;
  for (int a = 0; a < 3; ++a) r.origin[a] = target[a] - back * r.dir[a];
  return r;
}

// A unit direction at `elevation` above the horizontal (negative: downwards), azimuth `az`.
void Direction(double elevation, double az, double* d) {
  d[0] = std::cos(elevation) * std::cos(az);
  d[1] = std::cos(elevation) * std::sin(az);
  d[2] = std::sin(elevation);
}

mesh::MeshData Landscape(SceneSize size, double vegetation, uint64_t seed,
                              const std::string& dir) {
  mesh::LandscapeOptions o;
  o.grid = Small(size) ? 96 : 512;
  o.cell_size = 2.0;
  o.vegetation = vegetation;
  o.origin = kUtm;
  o.seed = seed;
  return testing::LandscapeMesh(o, dir);
}

// A vertex of the mesh, for aiming at the surface or the vegetation.
const double* RandomVertex(const mesh::MeshData& mesh, Random& rnd) {
  const uint64_t v = std::min<uint64_t>(mesh.vertex_count() - 1,
                                        static_cast<uint64_t>(rnd.Unit() * mesh.vertex_count()));
  return &mesh.xyz[3 * v];
}

// Rays from sensors `range` (1–5 km) from the scene's centre and `height` (200–1500 m) above its
// top at targets near the mesh's vertices; directions rounded to f32 unless `f64`.
struct SensorShell {
  double range_min = 1000, range_max = 5000;
  double height_min = 200, height_max = 1500;
  bool f64 = false;
};

std::vector<Ray> CameraRays(const mesh::MeshData& mesh, size_t count, double jitter, uint64_t seed,
                            const SensorShell& shell = {}) {
  const Box b = testing::MeshBounds(mesh);
  Random rnd(seed);
  std::vector<Ray> rays;
  rays.reserve(count);
  for (size_t i = 0; i < count; ++i) {
    const double* v = RandomVertex(mesh, rnd);
    const double target[3] = {v[0] + jitter * rnd.Uniform(-1, 1), v[1] + jitter * rnd.Uniform(-1, 1),
                              v[2] + jitter * rnd.Uniform(-1, 1)};
    const double range = rnd.Uniform(shell.range_min, shell.range_max);
    const double az = rnd.Uniform(0, 2 * std::numbers::pi);
    const double eye[3] = {0.5 * (b[0] + b[3]) + range * std::cos(az),
                           0.5 * (b[1] + b[4]) + range * std::sin(az),
                           b[5] + rnd.Uniform(shell.height_min, shell.height_max)};
    double d[3] = {target[0] - eye[0], target[1] - eye[1], target[2] - eye[2]};
    const double len = std::sqrt(Dot3(d, d));
    for (double& c : d) c /= len;
    Ray r;
    for (int a = 0; a < 3; ++a) {
      r.origin[a] = eye[a];
      r.dir[a] = shell.f64 ? d[a] : static_cast<float>(d[a]);
    }
    rays.push_back(r);
  }
  return rays;
}

// Rays from above the mesh's top, down at up to 45° from the vertical.
std::vector<Ray> FromAbove(const mesh::MeshData& mesh, size_t count, uint64_t seed) {
  const Box b = testing::MeshBounds(mesh);
  Random rnd(seed);
  std::vector<Ray> rays(count);
  for (Ray& r : rays) {
    r.origin[0] = rnd.Uniform(b[0], b[3]);
    r.origin[1] = rnd.Uniform(b[1], b[4]);
    r.origin[2] = b[5] + rnd.Uniform(1, 50);
    double d[3];
    Direction(-rnd.Uniform(45, 90) * kDegree, rnd.Uniform(0, 2 * std::numbers::pi), d);
    for (int a = 0; a < 3; ++a) r.dir[a] = static_cast<float>(d[a]);
  }
  return rays;
}

// Rays at a point from above (within 10° of the vertical) or at a slant (20–70° elevation).
Ray AimFromAboveOrSlant(const double* target, size_t i, Random& rnd) {
  const double elevation = i % 2 == 0 ? rnd.Uniform(80, 90) : rnd.Uniform(20, 70);
  double d[3];
  Direction(-elevation * kDegree, rnd.Uniform(0, 2 * std::numbers::pi), d);
  return Aim(target, d, rnd.Uniform(5, 500), std::pow(10.0, rnd.Uniform(-1, 1)));
}

// Boxes of each run's vertices.
std::vector<Box> RunBoxes(const mesh::MeshData& mesh,
                          const std::vector<std::vector<uint64_t>>& runs) {
  std::vector<Box> boxes;
  for (const auto& run : runs) {
    Box b = {kInfinity, kInfinity, kInfinity, -kInfinity, -kInfinity, -kInfinity};
    for (uint64_t f : run) {
      for (int k = 0; k < 3; ++k) {
        const double* v = &mesh.xyz[3 * mesh.facets[3 * f + k]];
        for (int a = 0; a < 3; ++a) {
          b[a] = std::min(b[a], v[a]);
          b[a + 3] = std::max(b[a + 3], v[a]);
        }
      }
    }
    if (!run.empty()) boxes.push_back(b);
  }
  return boxes;
}

// A scene at UTM coordinates, named.
AccuracyScene Named(const char* name, const char* title) {
  AccuracyScene s;
  s.name = name;
  s.title = title;
  s.utm = true;
  return s;
}

// False for a face in the plane of the terrain's rim (x or y at the heightfield's first or last
// grid line): a ray in that plane grazes the mesh's open edge, where hit or miss is a convention
// (the reference counts closed edges, Embree does not). `terrain` bounds the heightfield.
bool FaceIsSeam(const Box& b, int axis, int side, const Box& terrain) {
  const double at = b[axis + 3 * side];
  return axis == 2 || (at != terrain[axis] && at != terrain[axis + 3]);
}

double Heights(int i, int j) {
  return 3.0 * std::sin(i / 17.0) * std::cos(j / 23.0) + 0.02 * i;
}

// Ray k of a set aimed at grid point (i, j) of a heightfield whose vertex(i, j) gives its
// vertices: by k % 4 at the vertex itself, or at a random point of the edge along x, the edge
// along y or the cell diagonal from it; from above or at a slant (AimFromAboveOrSlant).
template <class Vertex>
Ray AimAtGridFeature(Vertex vertex, int i, int j, size_t k, Random& rnd) {
  const double* a = vertex(i, j);
  const double* b = nullptr;
  switch (k % 4) {
    case 0: b = a; break;                      // the vertex itself
    case 1: b = vertex(i + 1, j); break;       // an edge along x
    case 2: b = vertex(i, j + 1); break;       // an edge along y
    default: b = vertex(i + 1, j + 1); break;  // a cell diagonal
  }
  const double u = b == a ? 0.0 : rnd.Unit();
  const double target[3] = {a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]),
                            a[2] + u * (b[2] - a[2])};
  return AimFromAboveOrSlant(target, k / 4, rnd);
}

// A shrub of `leaves` leaf triangles (edges edge_lo..edge_hi) in the ball of `radius` about c.
void AddShrub(mesh::MeshData& m, const double c[3], double radius, int leaves, double edge_lo,
              double edge_hi, Random& rnd) {
  for (int l = 0; l < leaves; ++l) {
    double q[3];
    do {
      for (double& x : q) x = rnd.Uniform(-1, 1);
    } while (Dot3(q, q) > 1);
    const double edge = rnd.Uniform(edge_lo, edge_hi);
    const uint64_t v = m.vertex_count();
    for (int k = 0; k < 3; ++k) {
      for (int a = 0; a < 3; ++a) m.xyz.push_back(c[a] + radius * q[a] + edge * rnd.Uniform(-1, 1));
    }
    m.facets.insert(m.facets.end(), {v, v + 1, v + 2});
  }
}

// A camera ray at `target` from range_lo..range_hi away horizontally, rise_lo..rise_hi above it.
Ray RayFromAfar(const double target[3], double range_lo, double range_hi, double rise_lo,
                double rise_hi, Random& rnd) {
  const double range = rnd.Uniform(range_lo, range_hi), az = rnd.Uniform(0, 2 * std::numbers::pi);
  const double eye[3] = {target[0] + range * std::cos(az), target[1] + range * std::sin(az),
                         target[2] + rnd.Uniform(rise_lo, rise_hi)};
  double d[3] = {target[0] - eye[0], target[1] - eye[1], target[2] - eye[2]};
  const double len = std::sqrt(Dot3(d, d));
  Ray r;
  for (int a = 0; a < 3; ++a) {
    r.origin[a] = eye[a];
    r.dir[a] = static_cast<float>(d[a] / len);
  }
  return r;
}

}  // namespace

std::vector<std::vector<uint64_t>> PartitionerRuns(const mesh::MeshData& mesh,
                                                   uint64_t min_facets) {
  const uint64_t n = mesh.facet_count();
  int bits = 0;
  while (min_facets > 0 && (min_facets << bits) < n) ++bits;
  return testing::MortonRuns(mesh, size_t{1} << bits);
}

AccuracyScene UtmCamera(SceneSize size, const std::string& dir) {
  AccuracyScene s = Named("utm_camera", "1 UTM terrain, camera 1-5 km");
  s.mesh = Landscape(size, 1.0, 11, dir);
  s.runs = PartitionerRuns(s.mesh, MinFacets(size));
  s.random = CameraRays(s.mesh, RandomRays(size), 0.5, 101);
  return s;
}

AccuracyScene Flyover(SceneSize size, const std::string& dir) {
  AccuracyScene s = Named("flyover", "9 UTM terrain, flyover 10 km, f64 rays");
  s.mesh = Landscape(size, 1.0, 19, dir);
  s.runs = PartitionerRuns(s.mesh, MinFacets(size));
  SensorShell shell;
  shell.range_min = 8000;
  shell.range_max = 10000;
  shell.height_min = 3000;
  shell.height_max = 6000;  // 8.5–11.7 km slant range
  shell.f64 = true;
  s.random = CameraRays(s.mesh, RandomRays(size), 0.5, 109, shell);
  return s;
}

AccuracyScene SharedEdges(SceneSize size) {
  AccuracyScene s = Named("shared_edges", "2 shared edges and vertices");
  const int n = Small(size) ? 128 : 700;
  // Chunk lines fall inside cells, so seams also run along cell diagonals.
  const int cut = Small(size) ? 5 : 8;
  const double cell = 1.0;
  s.mesh = testing::GridMesh(n, n, cell, kUtm, Heights);
  s.runs = testing::GridRuns(s.mesh, cut, cut);
  s.random = testing::LandscapeRays(testing::MeshBounds(s.mesh), RandomRays(size), 102);
  Random rnd(202);
  auto vertex = [&](int i, int j) { return &s.mesh.xyz[3 * (static_cast<size_t>(j) * (n + 1) + i)]; };
  const size_t count = AimedRays(size);
  for (size_t k = 0; k < count; ++k) {
    // A third of the targets on the grid lines that are chunk seams.
    int i = rnd.Int(1, n - 1), j = rnd.Int(1, n - 1);
    if (k % 3 == 0) i = n * rnd.Int(1, cut) / cut;
    if (k % 3 == 1) j = n * rnd.Int(1, cut) / cut;
    i = std::clamp(i, 1, n - 2);
    j = std::clamp(j, 1, n - 2);
    s.aimed.push_back(AimAtGridFeature(vertex, i, j, k, rnd));
  }
  return s;
}

AccuracyScene Grazing(SceneSize size) {
  AccuracyScene s = Named("grazing", "3 grazing rays");
  const int n = Small(size) ? 128 : 700;
  const double cell = 1.0;
  // Exactly flat for x below the middle, then a 2 % slope with a centimetre ripple.
  auto height = [n](int i, int j) {
    if (i <= n / 2) return 0.0;
    return 0.02 * (i - n / 2) + 0.01 * std::sin(0.3 * i + 0.7 * j);
  };
  s.mesh = testing::GridMesh(n, n, cell, kUtm, height);
  s.runs = PartitionerRuns(s.mesh, MinFacets(size));
  Random rnd(103);
  const size_t count = RandomRays(size);
  for (size_t k = 0; k < count; ++k) {
    // A target inside the grid, on the flat half or the slope.
    const double fx = rnd.Uniform(2, n - 2), fy = rnd.Uniform(2, n - 2);
    const int i = static_cast<int>(fx), j = static_cast<int>(fy);
    const double ux = fx - i, uy = fy - j;
    // The cell's lower-right triangle holds ux >= uy (GridMesh's split).
    const double h00 = height(i, j), h11 = height(i + 1, j + 1);
    const double z = ux >= uy ? h00 + ux * (height(i + 1, j) - h00) + uy * (h11 - height(i + 1, j))
                              : h00 + uy * (height(i, j + 1) - h00) + ux * (h11 - height(i, j + 1));
    const double target[3] = {kUtm[0] + fx * cell, kUtm[1] + fy * cell, kUtm[2] + z};
    // 0.001° to 3° below the horizontal; one ray in 20 exactly horizontal, a millimetre up.
    double d[3];
    const double az = rnd.Uniform(0, 2 * std::numbers::pi);
    if (k % 20 == 0) {
      Direction(0, az, d);
      const double above[3] = {target[0], target[1], target[2] + 1e-3};
      s.random.push_back(Aim(above, d, rnd.Uniform(10, 300)));
      continue;
    }
    Direction(-std::pow(10.0, rnd.Uniform(-3, std::log10(3.0))) * kDegree, az, d);
    s.random.push_back(Aim(target, d, rnd.Uniform(10, 300), std::pow(10.0, rnd.Uniform(-1, 1))));
  }
  return s;
}

AccuracyScene ChunkFaces(SceneSize size, const std::string& dir) {
  AccuracyScene s = Named("chunk_faces", "4 rays on chunk faces");
  s.mesh = Landscape(size, 1.0, 14, dir);
  const int cut = Small(size) ? 8 : 16;
  s.runs = testing::GridRuns(s.mesh, cut, cut);
  const std::vector<Box> boxes = RunBoxes(s.mesh, s.runs);
  const Box all = testing::MeshBounds(s.mesh);
  // The heightfield's vertices come first in a generated landscape, a (grid+1)² block.
  const double extent = double(Small(size) ? 96 : 512) * 2.0;
  const Box terrain = {kUtm[0], kUtm[1], 0, kUtm[0] + extent, kUtm[1] + extent, 0};
  Random rnd(104);
  const size_t count = RandomRays(size);
  for (size_t k = 0; k < count; ++k) {
    const Box& b = boxes[static_cast<size_t>(rnd.Int(0, static_cast<int>(boxes.size())))];
    const int axis = rnd.Int(0, 3), side = rnd.Int(0, 2);
    const bool seam = FaceIsSeam(b, axis, side, terrain);
    double o[3];
    for (int a = 0; a < 3; ++a) o[a] = rnd.Uniform(b[a], b[a + 3]);
    o[axis] = b[axis + 3 * side];  // exactly on the face
    double d[3];
    Ray r;
    switch (k % 3 == 1 && !seam ? 0 : k % 3) {  // in the rim's plane: from it instead
      case 0:  // from the face, into or out of the box, downwards
        Direction(-rnd.Uniform(5, 85) * kDegree, rnd.Uniform(0, 2 * std::numbers::pi), d);
        break;
      case 1:  // within the face's plane (an exactly zero component), downwards
        Direction(-rnd.Uniform(5, 60) * kDegree, rnd.Uniform(0, 2 * std::numbers::pi), d);
        if (axis == 2) {  // a horizontal face: along it, horizontally
          d[2] = 0;
        } else {
          d[axis] = 0;
        }
        break;
      default: {  // long, low and nearly level: across many chunks
        o[0] = all[0] + rnd.Uniform(0, 0.1) * (all[3] - all[0]);
        o[1] = all[1] + rnd.Uniform(0, 0.1) * (all[4] - all[1]);
        o[2] = all[5] + rnd.Uniform(0, 5);
        Direction(-rnd.Uniform(0.5, 4) * kDegree, rnd.Uniform(20, 70) * kDegree, d);
        break;
      }
    }
    for (int a = 0; a < 3; ++a) {
      r.origin[a] = o[a];
      r.dir[a] = static_cast<float>(d[a]);
    }
    s.random.push_back(r);
  }
  return s;
}

AccuracyScene Secondary(SceneSize size, const std::string& dir) {
  AccuracyScene s = Named("secondary", "5 secondary rays");
  s.mesh = Landscape(size, 2.0, 15, dir);
  s.runs = PartitionerRuns(s.mesh, MinFacets(size));
  s.random = FromAbove(s.mesh, RandomRays(size), 105);
  return s;
}

AccuracyScene Slivers(SceneSize size) {
  AccuracyScene s = Named("slivers", "6 slivers and degenerate facets");
  const int n = Small(size) ? 96 : 400;
  const double cell = 1.0;
  mesh::MeshData& m = s.mesh;
  auto grid_id = [n](int i, int j) { return static_cast<uint64_t>(j) * (n + 1) + i; };
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) {
      m.xyz.insert(m.xyz.end(), {kUtm[0] + i * cell, kUtm[1] + j * cell, kUtm[2] + Heights(i, j)});
    }
  }
  Random rnd(106);
  std::vector<double> aim_points;  // xyz of surface points to aim at
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const uint64_t v00 = grid_id(i, j), v10 = grid_id(i + 1, j), v11 = grid_id(i + 1, j + 1),
                     v01 = grid_id(i, j + 1);
      // The lower-right triangle split at a point 10^-6 cells off the diagonal into it: two
      // ordinary triangles and a sliver along the diagonal.
      const double t = rnd.Uniform(0.2, 0.8), off = 1e-6;
      // Copies: the vertex array grows below.
      double p00[3], p10[3], p11[3];
      std::copy_n(&m.xyz[3 * v00], 3, p00);
      std::copy_n(&m.xyz[3 * v10], 3, p10);
      std::copy_n(&m.xyz[3 * v11], 3, p11);
      double mid[3];
      for (int a = 0; a < 3; ++a) mid[a] = p00[a] + t * (p11[a] - p00[a]);
      mid[0] += off * cell;  // towards (i+1, j): inside the lower-right triangle
      mid[1] -= off * cell;
      // Keep the split point on the triangle's plane: z from the plane through p00, p10, p11.
      const double ux = (mid[0] - p00[0]) / cell, uy = (mid[1] - p00[1]) / cell;
      mid[2] = p00[2] + ux * (p10[2] - p00[2]) + uy * (p11[2] - p10[2]);
      const uint64_t vm = m.vertex_count();
      m.xyz.insert(m.xyz.end(), mid, mid + 3);
      m.facets.insert(m.facets.end(), {v00, v10, vm, v10, v11, vm, v11, v00, vm});
      m.facets.insert(m.facets.end(), {v00, v11, v01});
      if ((i + 3 * j) % 7 == 0 && i > 0 && j > 0) {
        // Zero-area facets (a repeated vertex) along the diagonal, aimed at through its end and
        // its middle.
        const uint64_t f = m.facet_count();
        m.facets.insert(m.facets.end(), {v00, v00, v11, v10, v11, v11});
        s.degenerate.push_back(f);
        s.degenerate.push_back(f + 1);
        aim_points.insert(aim_points.end(), p00, p00 + 3);
        for (int a = 0; a < 3; ++a) aim_points.push_back(p00[a] + 0.5 * (p11[a] - p00[a]));
      }
      // The sliver's own middle and a point on the diagonal it shares (inner cells only: a ray
      // aimed at the mesh's rim may pass it by a rounding).
      if (i == 0 || j == 0 || i == n - 1 || j == n - 1) continue;
      for (int a = 0; a < 3; ++a) aim_points.push_back((p00[a] + p11[a] + mid[a]) / 3);
      for (int a = 0; a < 3; ++a) aim_points.push_back(p00[a] + rnd.Unit() * (p11[a] - p00[a]));
    }
  }
  s.runs = PartitionerRuns(s.mesh, MinFacets(size));
  s.random = testing::LandscapeRays(testing::MeshBounds(s.mesh), RandomRays(size), 106);
  const size_t points = aim_points.size() / 3, count = std::min(AimedRays(size), points);
  for (size_t k = 0; k < count; ++k) {
    const size_t p = std::min(points - 1, static_cast<size_t>(rnd.Unit() * points));
    s.aimed.push_back(AimFromAboveOrSlant(&aim_points[3 * p], k, rnd));
  }
  return s;
}

AccuracyScene DenseVegetation(SceneSize size) {
  AccuracyScene s = Named("dense_vegetation", "7 centimetre leaves in 10 km");
  const int n = Small(size) ? 50 : 100;
  const double cell = 10000.0 / n;
  auto hills = [](int i, int j) { return 40.0 * std::sin(i / 9.0) * std::cos(j / 7.0); };
  s.mesh = testing::GridMesh(n, n, cell, kUtm, hills);
  mesh::MeshData& m = s.mesh;
  const int shrubs = Small(size) ? 40 : 500;
  const int leaves = Small(size) ? 500 : 1000;
  Random rnd(107);
  std::vector<double> centres;
  for (int p = 0; p < shrubs; ++p) {
    // On a terrain vertex, so that the shrub stands on the ground without computing the surface.
    const int i = rnd.Int(1, n), j = rnd.Int(1, n);
    const double* g = &m.xyz[3 * (static_cast<size_t>(j) * (n + 1) + i)];
    const double radius = rnd.Uniform(0.5, 1.5);
    const double c[3] = {g[0], g[1], g[2] + radius};
    centres.insert(centres.end(), {c[0], c[1], c[2], radius});
    AddShrub(m, c, radius, leaves, 0.01, 0.03, rnd);
  }
  s.runs = PartitionerRuns(s.mesh, MinFacets(size));
  // Camera rays at the shrubs (most hit leaves, some pass through to the ground), and one in
  // five at the open terrain.
  const Box b = testing::MeshBounds(m);
  const size_t count = RandomRays(size);
  for (size_t k = 0; k < count; ++k) {
    double target[3];
    if (k % 5 == 4) {
      target[0] = rnd.Uniform(b[0], b[3]);
      target[1] = rnd.Uniform(b[1], b[4]);
      target[2] = kUtm[2];
    } else {
      const double* c = &centres[4 * static_cast<size_t>(rnd.Int(0, shrubs))];
      for (int a = 0; a < 3; ++a) target[a] = c[a] + c[3] * rnd.Uniform(-1, 1);
    }
    s.random.push_back(RayFromAfar(target, 1000, 5000, 100, 800, rnd));
  }
  return s;
}

std::vector<std::vector<uint64_t>> AdaptiveRuns(const mesh::MeshData& mesh, uint64_t min_facets,
                                                uint64_t max_facets) {
  const uint64_t n = mesh.facet_count();
  int base = 0;
  while (min_facets > 0 && (min_facets << base) < n) ++base;
  const std::array<double, 6> box = testing::MeshBounds(mesh);
  const partition::MortonFrame frame = partition::MortonFrame::FromBox(box.data());
  std::vector<uint64_t> code(n);
  for (uint64_t f = 0; f < n; ++f) {
    const uint64_t* v = &mesh.facets[3 * f];
    double c[2];
    for (int a = 0; a < 2; ++a) {
      c[a] = (mesh.xyz[3 * v[0] + a] + mesh.xyz[3 * v[1] + a] + mesh.xyz[3 * v[2] + a]) / 3.0;
    }
    code[f] = frame.CentroidCode64(c[0], c[1]);
  }
  // Cells keyed by their start on the curve; a cell above M is replaced by its children.
  std::map<uint64_t, std::pair<int, std::vector<uint64_t>>> cells;
  std::vector<std::pair<int, std::vector<uint64_t>>> todo;
  {
    std::map<uint64_t, std::vector<uint64_t>> by_prefix;
    for (uint64_t f = 0; f < n; ++f) by_prefix[partition::CellPrefix(code[f], base)].push_back(f);
    for (auto& [h, facets] : by_prefix) todo.emplace_back(base, std::move(facets));
  }
  while (!todo.empty()) {
    auto [bits, facets] = std::move(todo.back());
    todo.pop_back();
    const uint64_t h = partition::CellPrefix(code[facets[0]], bits);
    if (max_facets == 0 || facets.size() <= max_facets || bits + 2 > 64) {
      cells[partition::CellStart(h, bits)] = {bits, std::move(facets)};
      continue;
    }
    std::vector<uint64_t> child[4];
    for (uint64_t f : facets) child[partition::CellPrefix(code[f], bits + 2) & 3].push_back(f);
    for (auto& c : child) {
      if (!c.empty()) todo.emplace_back(bits + 2, std::move(c));
    }
  }
  std::vector<std::vector<uint64_t>> runs;
  for (auto& [start, cell] : cells) runs.push_back(std::move(cell.second));
  return runs;
}

AccuracyScene ClusteredVegetation(SceneSize size) {
  AccuracyScene s = Named("clustered", "8 dense stands, adaptive headers");
  const int n = Small(size) ? 128 : 600;
  s.mesh = testing::GridMesh(n, n, 1.0, kUtm, Heights);
  mesh::MeshData& m = s.mesh;
  auto vertex = [&](int i, int j) { return &m.xyz[3 * (static_cast<size_t>(j) * (n + 1) + i)]; };
  const int stands = 3, shrubs = Small(size) ? 12 : 60, leaves = 400;
  Random rnd(108);
  std::vector<double> centres;  // x, y, z, radius of every shrub
  std::vector<std::array<int, 2>> stand_at;
  for (int k = 0; k < stands; ++k) {
    const std::array<int, 2> at = {rnd.Int(n / 6, 5 * n / 6), rnd.Int(n / 6, 5 * n / 6)};
    stand_at.push_back(at);
    for (int p = 0; p < shrubs; ++p) {
      const int i = std::clamp(at[0] + rnd.Int(-4, 5), 1, n - 1);
      const int j = std::clamp(at[1] + rnd.Int(-4, 5), 1, n - 1);
      const double* g = vertex(i, j);
      const double radius = rnd.Uniform(0.5, 1.5);
      const double c[3] = {g[0], g[1], g[2] + radius};
      centres.insert(centres.end(), {c[0], c[1], c[2], radius});
      AddShrub(m, c, radius, leaves, 0.05, 0.2, rnd);
    }
  }
  const uint64_t min_facets = Small(size) ? 1024 : 20000;
  s.runs = AdaptiveRuns(s.mesh, min_facets, 4 * min_facets);
  // Camera rays: half at the stands, half anywhere.
  const Box b = testing::MeshBounds(m);
  for (size_t k = 0; k < RandomRays(size); ++k) {
    double target[3];
    if (k % 2 == 0) {
      target[0] = rnd.Uniform(b[0], b[3]);
      target[1] = rnd.Uniform(b[1], b[4]);
      target[2] = kUtm[2];
    } else {
      const double* c = &centres[4 * static_cast<size_t>(rnd.Int(0, stands * shrubs))];
      for (int a = 0; a < 3; ++a) target[a] = c[a] + c[3] * rnd.Uniform(-1, 1);
    }
    s.random.push_back(RayFromAfar(target, 300, 2000, 50, 500, rnd));
  }
  // Aimed rays at ground vertices and edges; a third within 40 cells of a stand, where the
  // small cells and their seams are.
  for (size_t k = 0; k < AimedRays(size); ++k) {
    int i = rnd.Int(1, n - 1), j = rnd.Int(1, n - 1);
    if (k % 3 == 0) {
      const std::array<int, 2>& at = stand_at[static_cast<size_t>(rnd.Int(0, stands))];
      i = at[0] + rnd.Int(-40, 41);
      j = at[1] + rnd.Int(-40, 41);
    }
    i = std::clamp(i, 1, n - 2);
    j = std::clamp(j, 1, n - 2);
    s.aimed.push_back(AimAtGridFeature(vertex, i, j, k, rnd));
  }
  return s;
}

std::vector<AccuracyScene> AllScenes(SceneSize size, const std::string& dir) {
  std::vector<AccuracyScene> scenes;
  scenes.push_back(UtmCamera(size, dir));
  scenes.push_back(SharedEdges(size));
  scenes.push_back(Grazing(size));
  scenes.push_back(ChunkFaces(size, dir));
  scenes.push_back(Secondary(size, dir));
  scenes.push_back(Slivers(size));
  scenes.push_back(DenseVegetation(size));
  scenes.push_back(ClusteredVegetation(size));
  scenes.push_back(Flyover(size, dir));
  return scenes;
}

}  // namespace mortar::raycast::accuracy
