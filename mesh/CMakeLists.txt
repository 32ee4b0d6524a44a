# mortar_mesh: the mesh format (reader, writer, validator), the OBJ/PLY/STL converters and the
# landscape generator. No MPI: mortar-mesh runs anywhere.
add_library(mortar_mesh
  mesh_format.cc
  mesh_reader.cc
  mesh_writer.cc
  mesh_validate.cc
  convert.cc
  convert_obj.cc
  convert_ply.cc
  convert_stl.cc
  landscape.cc
  noise.cc
  terrain.cc
  vegetation.cc
)
target_link_libraries(mortar_mesh PUBLIC mortar_common)

add_executable(mortar-mesh tools/mortar_mesh.cc)
target_link_libraries(mortar-mesh PRIVATE mortar_mesh CLI11::CLI11 spdlog::spdlog
                      nlohmann_json::nlohmann_json)
