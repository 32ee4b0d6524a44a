# End-to-end tests of mortard: real servers under mpiexec on localhost, driven through the client
# library, the generated stubs and mortar-query. Each binary is a DRIVER test run at np = 1, 2, 3.
add_library(mortar_server_test_support STATIC server_process.cc server_test_util.cc)
target_link_libraries(mortar_server_test_support
  PUBLIC mortar_client mortar_raycast_test_util mortar_test_support)

foreach(name correctness api lifecycle)
  add_executable(server_${name}_test server_${name}_test.cc)
  target_link_libraries(server_${name}_test PRIVATE mortar_server_test_support
                        GTest::gtest_main nlohmann_json::nlohmann_json)
  add_dependencies(server_${name}_test mortard mortar_query)
  mortar_add_mpi_test(NAME server_${name} TARGET server_${name}_test DRIVER NP 1 2 3
                      TIMEOUT 300)
endforeach()
