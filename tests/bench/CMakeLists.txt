# Benchmarks: they print figures and are not tests. Run tests/bench/partition_bench.sh.
add_executable(exchange_bench exchange_bench.cc)
target_link_libraries(exchange_bench PRIVATE mortar_partition)
