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
  PRIVATE nlohmann_json::nlohmann_json Threads::Threads)

# --- Converters: OBJ, PLY, STL -> MeshData ---

# --- Landscape generator and whole-file validation ---

# --- Partition pipeline ---

# --- Tools ---
