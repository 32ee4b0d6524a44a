# --- Partition pipeline (unit and MPI) ---
# Unit tests of the pure parts, one binary per module.
foreach(module morton slice_load remap assign scene_chunk manifest)
  mortar_add_gtest(NAME partition_${module}_test SOURCES ${module}_test.cc LIBS mortar_partition)
endforeach()

add_executable(exchange_mpi_test exchange_mpi_test.cc)
target_link_libraries(exchange_mpi_test PRIVATE mortar_partition mortar_mpi_gtest_main)
mortar_add_mpi_test(NAME exchange_mpi TARGET exchange_mpi_test NP 1 2 3 4 TIMEOUT 120)

# End-to-end: mortar-partition under mpiexec, checked by the repository's own conformance check and
# by shared/tools/check_chunks.py where ../shared is beside the checkout. The fixture
# makes the meshes and their np=1 reference partitions once, into the build tree.
set(MORTAR_E2E_DATA ${CMAKE_BINARY_DIR}/tests/e2e-data)
add_executable(partition_e2e_test partition_e2e_test.cc)
target_link_libraries(partition_e2e_test PRIVATE mortar_partition mortar_chunk_conformance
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

# The repository's own chunk-directory check against what mortar-partition writes, and broken
# copies of it.
add_executable(partition_chunk_conformance_test chunk_conformance_test.cc)
target_link_libraries(partition_chunk_conformance_test PRIVATE mortar_chunk_conformance
                      GTest::gtest_main nlohmann_json::nlohmann_json)
add_dependencies(partition_chunk_conformance_test mortar-partition mortar-mesh)
mortar_add_mpi_test(NAME partition_chunk_conformance TARGET partition_chunk_conformance_test
                    DRIVER NP 2 TIMEOUT 120)

add_executable(partition_bad_input_test partition_bad_input_test.cc)
target_link_libraries(partition_bad_input_test PRIVATE mortar_test_support GTest::gtest_main)
add_dependencies(partition_bad_input_test mortar-partition)
mortar_add_mpi_test(NAME partition_bad_input TARGET partition_bad_input_test DRIVER NP 1 2 3 4
                    TIMEOUT 600)
