# mortar_client: ray/hit files and the gRPC client of the ray service; mortar-query. Builds on
# common/ and proto/ alone: no MPI, no Embree.
add_library(mortar_client
  client.cc
  connect.cc
  gateway_set.cc
  gateway_pool.cc
  trace_camera.cc
  facet_calls.cc
  multi_hit_file.cc
  csv_fields.cc
  grpc_status.cc
  rpc_messages.cc
  ray_files.cc
  ray_writers.cc
)
# Installed as Mortar::client (cmake/MortarInstall.cmake): <mortar/client/client.h>.
target_include_directories(mortar_client PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_compile_features(mortar_client PUBLIC cxx_std_20)  # std::span in client.h
target_link_libraries(mortar_client
  PUBLIC mortar_common mortar_proto absl::status absl::statusor absl::strings Threads::Threads)

find_package(PNG REQUIRED)
add_executable(mortar_query tools/mortar_query.cc tools/progress_bar.cc tools/facet_query.cc
               tools/facet_commands.cc tools/intersect_all_command.cc tools/render_command.cc tools/png_image.cc
               tools/cli_options.cc)
set_target_properties(mortar_query PROPERTIES OUTPUT_NAME mortar-query)
target_link_libraries(mortar_query PRIVATE mortar_client CLI11::CLI11 PNG::PNG)
add_subdirectory(python)
