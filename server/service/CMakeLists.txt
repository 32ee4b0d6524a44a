# mortar_server_service: mortar.v1.RayService on rank 0: calls and streams, the batch and answer
# codecs, FacetQuery and GetFacets, who may call. Hands the engine Jobs.
add_library(mortar_server_service
  batch_codec.cc
  camera_stream.cc
  facet_answer.cc
  facet_query.cc
  facet_reader.cc
  grpc_status.cc
  ray_service.cc
  ray_service_jobs.cc
  ray_stream.cc
  security.cc
  server_stats.cc
)
target_include_directories(mortar_server_service PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mortar_server_service
  PUBLIC mortar_server_engine mortar_server_startup mortar_proto gRPC::grpc++
  PRIVATE spdlog::spdlog OpenSSL::Crypto)
