# mortar_server_startup: mortard's settings and what every rank does before it serves: load the
# scene (the mesh or the chunk cache), exchange or read the halos, build the resident scene, and
# describe it (SceneInfo). Builds on the engine (the heap trimmer reads the rays in flight).
add_library(mortar_server_startup
  cpu_share.cc
  gateway_plan.cc
  halo_cache.cc
  halo_exchange.cc
  heap_trimmer.cc
  resident_scene.cc
  scene_info.cc
  scene_loader.cc
  server_options.cc
  signal_watcher.cc
)
target_include_directories(mortar_server_startup PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(mortar_server_startup PRIVATE MORTAR_VERSION="${PROJECT_VERSION}")
target_link_libraries(mortar_server_startup
  PUBLIC mortar_server_engine mortar_proto mortar_cli mortar_log CLI11::CLI11 TBB::tbb
  PRIVATE spdlog::spdlog Threads::Threads)
