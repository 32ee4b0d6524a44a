# Benchmarks: they print figures and are not tests. Run tests/bench/partition_bench.sh.
add_executable(exchange_bench exchange_bench.cc)
target_link_libraries(exchange_bench PRIVATE mortar_partition)

# Embree chunk scenes against the f64 reference: build/bin/raycast_bench [grid] [rays] [threads]
add_executable(raycast_bench raycast_bench.cc)
target_link_libraries(raycast_bench PRIVATE mortar_raycast_test_util GTest::gtest)

# LocalTracer over Morton chunks vs one whole-mesh scene:
# build/bin/local_tracer_bench [grid] [vegetation] [rays] [threads]
add_executable(local_tracer_bench local_tracer_bench.cc)
target_link_libraries(local_tracer_bench PRIVATE mortar_raycast_chunked_util TBB::tbb)
