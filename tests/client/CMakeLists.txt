# --- mortar_client: ray files, the gRPC client (against an in-process fake server), mortar-query ---
add_library(mortar_fake_ray_service STATIC fake_ray_service.cc fake_camera_facets.cc)
target_link_libraries(mortar_fake_ray_service PUBLIC mortar_client mortar_test_support)

mortar_add_gtest(NAME client_ray_files_test SOURCES ray_files_test.cc LIBS mortar_client)
mortar_add_gtest(NAME client_ray_files_errors_test SOURCES ray_files_errors_test.cc
                 LIBS mortar_client GTest::gmock)
mortar_add_gtest(NAME client_test SOURCES client_test.cc LIBS mortar_fake_ray_service GTest::gmock)
# Several gateways (ClientOptions::targets) against fakes: the pick, spreading and failover.
mortar_add_gtest(NAME client_targets_test SOURCES client_targets_test.cc
                 LIBS mortar_fake_ray_service GTest::gmock)
mortar_add_gtest(NAME client_mortar_query_test SOURCES mortar_query_test.cc
                 LIBS mortar_fake_ray_service GTest::gmock)
add_dependencies(client_mortar_query_test mortar_query)
# The binary's own path, so the test does not depend on MORTAR_BIN_DIR reaching its environment.
target_compile_definitions(client_mortar_query_test PRIVATE
                           MORTAR_QUERY_BINARY="$<TARGET_FILE:mortar_query>")

add_executable(fake_ray_server fake_ray_server_main.cc)
target_link_libraries(fake_ray_server PRIVATE mortar_fake_ray_service)

# The Python client's codec and argument checks, no server (tests/server has the live test).
add_test(NAME client_python_test
         COMMAND ${MORTAR_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python_client_test.py)
set_tests_properties(client_python_test PROPERTIES
  ENVIRONMENT "PYTHONPATH=$<TARGET_PROPERTY:mortar_python,MORTAR_PYTHON_DIR>" TIMEOUT 120)
# The Python client given several gateways, against fake_ray_server processes.
add_test(NAME client_python_targets_test
         COMMAND ${MORTAR_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python_targets_test.py)
set_tests_properties(client_python_targets_test PROPERTIES
  ENVIRONMENT
  "PYTHONPATH=$<TARGET_PROPERTY:mortar_python,MORTAR_PYTHON_DIR>;MORTAR_FAKE_RAY_SERVER=$<TARGET_FILE:fake_ray_server>"
  TIMEOUT 180)

# Two real mortards (np 1) serving the same mesh, as two gateways: answers through both equal
# those of one, mortar-query's --server list, and a stream outliving a server killed half way.
# Its support library is tests/server's (defined later in the tree: targets resolve at the end).
add_executable(client_gateways_test client_gateways_test.cc)
target_link_libraries(client_gateways_test PRIVATE mortar_server_test_support GTest::gtest_main)
add_dependencies(client_gateways_test mortard mortar_query)
mortar_add_mpi_test(NAME client_gateways TARGET client_gateways_test DRIVER NP 1 TIMEOUT 300)
