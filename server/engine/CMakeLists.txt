# mortar_server_engine: the serving loop of every rank (MPI between ranks, tracing in a TBB arena)
# and rank 0's jobs and their rounds. Builds on raycast/ (router, ItemTracer); the service hands it
# Jobs, so it needs neither gRPC nor the proto.
add_library(mortar_server_engine
  arena_tasks.cc
  engine.cc
  engine_travel.cc
  facet_block.cc
  facet_rounds.cc
  facet_work.cc
  forwarded_rays.cc
  job.cc
  job_rounds.cc
  next_round.cc
  peer_watch.cc
  rank_counters.cc
  rank_link.cc
  rank_messages.cc
  ray_relay.cc
  ray_budget.cc
  route_rays.cc
  routed_rounds.cc
  routing_window.cc
  travel_messages.cc
  whole_rounds.cc
)
target_include_directories(mortar_server_engine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mortar_server_engine
  PUBLIC mortar_raycast mortar_mpi TBB::tbb
  PRIVATE spdlog::spdlog)
