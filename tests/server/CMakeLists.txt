# End-to-end tests of mortard: real servers under mpiexec on localhost, driven through the client
# library, the generated stubs and mortar-query. Each binary is a DRIVER test run at np = 1, 2, 3.
add_library(mortar_server_test_support STATIC
  server_process.cc
  server_test_util.cc
  shared_server.cc)
target_link_libraries(mortar_server_test_support
  PUBLIC mortar_client mortar_raycast_test_util mortar_chunk_conformance)

foreach(name correctness api lifecycle)
  add_executable(server_${name}_test server_${name}_test.cc)
  target_link_libraries(server_${name}_test PRIVATE mortar_server_test_support
                        GTest::gtest_main nlohmann_json::nlohmann_json)
  add_dependencies(server_${name}_test mortard mortar_query)
  mortar_add_mpi_test(NAME server_${name} TARGET server_${name}_test DRIVER NP 1 2 3
                      TIMEOUT 300)
endforeach()

# Gateways on every rank (--gateways all): the same answers through each, and the drained stop.
add_executable(server_gateways_test server_gateways_test.cc)
target_link_libraries(server_gateways_test PRIVATE mortar_server_test_support GTest::gtest_main)
add_dependencies(server_gateways_test mortard)
mortar_add_mpi_test(NAME server_gateways TARGET server_gateways_test DRIVER NP 2 3 TIMEOUT 300)

# Who may call: tokens (SIGHUP reload), health, TLS and mutual TLS with certificates made by
# openssl at test time, and the refusal to listen off loopback unprotected.
add_executable(server_security_test server_security_test.cc)
target_link_libraries(server_security_test PRIVATE mortar_server_test_support GTest::gtest_main)
target_compile_definitions(server_security_test PRIVATE
  MORTAR_PYTHON_DIR="$<TARGET_PROPERTY:mortar_python,MORTAR_PYTHON_DIR>")
add_dependencies(server_security_test mortard mortar_query mortar_python)
mortar_add_mpi_test(NAME server_security TARGET server_security_test DRIVER NP 1 2 TIMEOUT 300)

# --max-inflight-rays: 16 clients of 64 MiB messages at once; rank 0's RSS under a bound.
# Slow under ASan (two bursts of 16 x 64 MiB and a call after each), hence its long timeout.
add_executable(server_load_test server_load_test.cc)
target_link_libraries(server_load_test PRIVATE mortar_server_test_support GTest::gtest_main)
add_dependencies(server_load_test mortard)
mortar_add_mpi_test(NAME server_load TARGET server_load_test DRIVER NP 1 2 TIMEOUT 900)

# TraceCamera: frames made on the server against the same frames sent as rays.
add_executable(server_camera_test server_camera_test.cc)
target_link_libraries(server_camera_test PRIVATE mortar_server_test_support
                      mortar_raycast_chunked_util GTest::gtest_main)
add_dependencies(server_camera_test mortard mortar_query)
mortar_add_mpi_test(NAME server_camera TARGET server_camera_test DRIVER NP 1 2 3 TIMEOUT 300)

# IntersectAll: every crossing against the reference's, at every rank count.
add_executable(server_intersect_all_test server_intersect_all_test.cc)
target_link_libraries(server_intersect_all_test PRIVATE mortar_server_test_support
                      GTest::gtest_main)
add_dependencies(server_intersect_all_test mortard mortar_query)
mortar_add_mpi_test(NAME server_intersect_all TARGET server_intersect_all_test DRIVER NP 1 2 3
                    TIMEOUT 300)

# mortar-query render, skyview and sun against the reference and analytic scenes.
add_executable(server_queries_test server_queries_test.cc)
target_link_libraries(server_queries_test PRIVATE mortar_server_test_support mortar_sky_view_scenes
                      GTest::gtest_main)
add_dependencies(server_queries_test mortard mortar_query)
mortar_add_mpi_test(NAME server_queries TARGET server_queries_test DRIVER NP 1 2 3 TIMEOUT 300)

# The Python client beside the C++ one on a live server; it runs the package and example.py from
# client/python, where the build writes the package's generated stubs.
add_executable(server_python_client_test server_python_client_test.cc)
target_link_libraries(server_python_client_test
                      PRIVATE mortar_server_test_support GTest::gtest_main)
target_compile_definitions(server_python_client_test PRIVATE
  MORTAR_PYTHON_DIR="$<TARGET_PROPERTY:mortar_python,MORTAR_PYTHON_DIR>")
add_dependencies(server_python_client_test mortard mortar_python)
mortar_add_mpi_test(NAME server_python_client TARGET server_python_client_test DRIVER NP 1 2 3
                    TIMEOUT 300)

# The halo exchange of watertight seams across ranks, against the one-process halos.
add_executable(server_halo_exchange_mpi_test halo_exchange_mpi_test.cc)
target_link_libraries(server_halo_exchange_mpi_test
                      PRIVATE mortar_server_startup mortar_raycast_chunked_util mortar_mpi_gtest_main)
mortar_add_mpi_test(NAME server_halo_exchange_mpi TARGET server_halo_exchange_mpi_test
                    NP 1 2 3 4 TIMEOUT 120)

# mortard's CPU share: the binding warning and the default tracing threads (the warning at start-up
# under a real --bind-to core is in server_lifecycle).
mortar_add_gtest(NAME server_cpu_share_test SOURCES cpu_share_test.cc LIBS mortar_server_startup)

# --max-inflight-rays' budget on its own: leases, waits, refusals naming the option, cancellation.
mortar_add_gtest(NAME server_ray_budget_test SOURCES ray_budget_test.cc LIBS mortar_server_engine)

# Freed heap memory given back to the kernel every --heap-trim-interval.
mortar_add_gtest(NAME server_heap_trimmer_test SOURCES heap_trimmer_test.cc LIBS mortar_server_startup)

# mortard's options: --help and --help-all, --layout, retired names on the command line and in
# --config.
mortar_add_gtest(NAME server_options_test SOURCES server_options_test.cc
                 LIBS mortar_server_startup GTest::gmock)

# Who may call, without a server: loopback addresses, the token file, the token check.
mortar_add_gtest(NAME server_security_unit_test SOURCES security_test.cc LIBS mortar_server_service)

# The serving engine with a fake tracer (no Embree): rounds, forwarding, merge, cancel, errors.
add_executable(server_engine_mpi_test engine_mpi_test.cc)
target_link_libraries(server_engine_mpi_test PRIVATE mortar_server_engine mortar_mpi_gtest_main)
mortar_add_mpi_test(NAME server_engine_mpi TARGET server_engine_mpi_test NP 1 2 3 TIMEOUT 120)

# Unit tests of the server's parts: the RayBatch codec (the one place rays are checked), the
# rank-to-rank messages, a job's handshake.
mortar_add_gtest(NAME server_batch_codec_test SOURCES batch_codec_test.cc LIBS mortar_server_service)
mortar_add_gtest(NAME server_rank_messages_test SOURCES rank_messages_test.cc LIBS mortar_server_engine)
mortar_add_gtest(NAME server_facet_query_test SOURCES facet_query_test.cc LIBS mortar_server_service)
mortar_add_gtest(NAME server_job_test SOURCES job_test.cc LIBS mortar_server_engine)
# A job's rounds without MPI: the mode chosen, routing, merge and forwarding; the shelf of arrays.
mortar_add_gtest(NAME server_job_rounds_test SOURCES job_rounds_test.cc LIBS mortar_server_engine)
mortar_add_gtest(NAME server_buffer_shelf_test SOURCES buffer_shelf_test.cc LIBS mortar_server_engine)
mortar_add_gtest(NAME server_peer_watch_test SOURCES peer_watch_test.cc LIBS mortar_server_engine)
mortar_add_gtest(NAME server_gateway_plan_test SOURCES gateway_plan_test.cc
                 LIBS mortar_server_startup)
mortar_add_gtest(NAME server_rank_counters_test SOURCES rank_counters_test.cc
                 LIBS mortar_server_engine)

# The halo files of a chunk cache: round trip, stale, short and damaged files.
mortar_add_gtest(NAME server_halo_cache_test SOURCES halo_cache_test.cc LIBS mortar_server_startup)
