// The benchmark's ray sets: a whole mesh read into memory, coherent pinhole-camera rays and
// incoherent cosine-weighted hemisphere rays from facet centroids, all deterministic.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/camera.h"
#include "common/ray.h"
#include "mesh/mesh_writer.h"

namespace mortar::bench {

// The whole .mesh file in memory.
absl::StatusOr<mesh::MeshData> ReadMesh(const std::string& path);

// A pinhole camera `distance` metres from the bounds' centre, 40 degrees above the horizon at
// azimuth 30 degrees, looking at the centre; side x side pixels in scanline order, unit directions.
std::vector<Ray> CameraRays(const std::array<double, 6>& bounds, size_t count,
                                     double distance);

// The pinhole camera of CameraRays as a common/camera.h camera (TraceCamera's): the same eye,
// view and field of view, side x side pixels. Its rays are f64 (Camera::PixelRay).
CameraSpec FrameCamera(const std::array<double, 6>& bounds, size_t count, double distance);

// `count` rays from random facet centroids, lifted slightly along the upward-turned normal, in
// cosine-weighted directions about it.
std::vector<Ray> HemisphereRays(const mesh::MeshData& mesh, size_t count,
                                         uint64_t seed);

}  // namespace mortar::bench
