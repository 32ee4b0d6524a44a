# --- Formats and I/O ---
mortar_add_gtest(NAME mesh_format_test SOURCES mesh_format_test.cc LIBS mortar_partition)

# --- Converters ---
mortar_add_gtest(NAME convert_obj_test SOURCES convert_obj_test.cc LIBS mortar_partition)
mortar_add_gtest(NAME convert_ply_test SOURCES convert_ply_test.cc LIBS mortar_partition)
mortar_add_gtest(NAME convert_stl_test SOURCES convert_stl_test.cc LIBS mortar_partition)
mortar_add_gtest(NAME convert_test SOURCES convert_test.cc LIBS mortar_partition)

# --- Landscape generator, validation and mortar-mesh ---
mortar_add_gtest(NAME landscape_test SOURCES landscape_test.cc LIBS mortar_partition)
mortar_add_gtest(NAME mesh_validate_test SOURCES mesh_validate_test.cc LIBS mortar_partition)
mortar_add_gtest(NAME mortar_mesh_tool_test SOURCES mortar_mesh_tool_test.cc
                 LIBS mortar_partition nlohmann_json::nlohmann_json)
add_dependencies(mortar_mesh_tool_test mortar-mesh)

# --- Partition pipeline (unit and MPI) ---
mortar_add_gtest(NAME partition_unit_test SOURCES partition_unit_test.cc LIBS mortar_partition)

# The main of every MPI GoogleTest binary: all ranks run all tests, failures reduced over ranks.
add_library(mortar_mpi_gtest_main STATIC ${PROJECT_SOURCE_DIR}/tests/common/mpi_gtest_main.cc)
target_link_libraries(mortar_mpi_gtest_main PUBLIC GTest::gtest MPI::MPI_CXX)

add_executable(exchange_mpi_test exchange_mpi_test.cc)
target_link_libraries(exchange_mpi_test PRIVATE mortar_partition mortar_mpi_gtest_main)
mortar_add_mpi_test(NAME exchange_mpi TARGET exchange_mpi_test NP 1 2 3 4 TIMEOUT 120)

# End-to-end: mortar-partition under mpiexec, checked by shared/tools/check_chunks.py. The fixture
# makes the meshes and their np=1 reference partitions once, into the build tree.
set(MORTAR_E2E_DATA ${CMAKE_BINARY_DIR}/tests/e2e-data)
add_executable(partition_e2e_test partition_e2e_test.cc)
target_link_libraries(partition_e2e_test PRIVATE mortar_partition mortar_test_support
                      GTest::gtest_main nlohmann_json::nlohmann_json)
add_dependencies(partition_e2e_test mortar-partition mortar-mesh)
add_test(NAME partition_e2e_setup COMMAND partition_e2e_test --gtest_filter=E2eData.*)
set_tests_properties(partition_e2e_setup PROPERTIES
  ENVIRONMENT "${MORTAR_TEST_ENV};MORTAR_E2E_DATA=${MORTAR_E2E_DATA}"
  FIXTURES_SETUP partition_e2e_data
  TIMEOUT 300
  LABELS mpi)
mortar_add_mpi_test(NAME partition_e2e TARGET partition_e2e_test DRIVER NP 1 2 3 4
                    ARGS --gtest_filter=-E2eData.* FIXTURES_REQUIRED partition_e2e_data
                    TIMEOUT 600)
foreach(np 1 2 3 4)
  set_property(TEST partition_e2e_np${np} APPEND PROPERTY
               ENVIRONMENT MORTAR_E2E_DATA=${MORTAR_E2E_DATA})
endforeach()

add_executable(partition_bad_input_test partition_bad_input_test.cc)
target_link_libraries(partition_bad_input_test PRIVATE mortar_test_support GTest::gtest_main)
add_dependencies(partition_bad_input_test mortar-partition)
mortar_add_mpi_test(NAME partition_bad_input TARGET partition_bad_input_test DRIVER NP 1 2 3 4
                    TIMEOUT 600)
