# mortar_partition: mesh formats, converters, the landscape generator and the MPI partitioner.
# No gRPC here; raycast/ and server/ build on it.
add_library(mortar_partition
  file_io.cc
  mesh_format.cc
  mesh_reader.cc
  mesh_writer.cc
)
target_include_directories(mortar_partition PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mortar_partition
  PUBLIC absl::status absl::statusor absl::strings MPI::MPI_CXX spdlog::spdlog
  PRIVATE nlohmann_json::nlohmann_json OpenSSL::Crypto Threads::Threads)

# --- Converters: OBJ, PLY, STL -> MeshData ---
target_sources(mortar_partition PRIVATE convert.cc convert_obj.cc convert_ply.cc convert_stl.cc)

# --- Landscape generator and whole-file validation ---
target_sources(mortar_partition PRIVATE
  landscape.cc
  mesh_validate.cc
  noise.cc
  terrain.cc
  vegetation.cc
)

# --- Partition pipeline ---
target_sources(mortar_partition PRIVATE
  assign.cc
  big_vector.cc
  chunk_builder.cc
  chunk_directory.cc
  exchange.cc
  manifest.cc
  morton.cc
  mpi_util.cc
  partitioner.cc
  remap.cc
  scene_chunk.cc
  slice_load.cc
)

# --- Tool: mortar-mesh ---
add_executable(mortar-mesh tools/mortar_mesh.cc)
target_link_libraries(mortar-mesh PRIVATE mortar_partition CLI11::CLI11 spdlog::spdlog
                      nlohmann_json::nlohmann_json)

# --- Tool: mortar-partition ---
add_executable(mortar-partition tools/mortar_partition.cc)
target_link_libraries(mortar-partition PRIVATE mortar_partition CLI11::CLI11)
