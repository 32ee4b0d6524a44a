include(cmake/MortarTesting.cmake)

# Helpers shared by the tests: subprocesses, temporary directories, small mesh writers.
add_library(mortar_test_support STATIC
  common/test_support.cc
)
target_include_directories(mortar_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mortar_test_support PUBLIC GTest::gtest)
target_compile_definitions(mortar_test_support PRIVATE
  MORTAR_TEST_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
  MORTAR_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  MORTAR_TEST_SHARED_DIR="${MORTAR_SHARED_DIR}"
  MORTAR_TEST_PYTHON="${MORTAR_PYTHON}"
  MORTAR_TEST_MPIEXEC="${MPIEXEC_EXECUTABLE}"
  MORTAR_TEST_MPIEXEC_FLAGS="${mortar_mpiexec_flags_env}")

# The main of every MPI GoogleTest binary: all ranks run all tests, failures reduced over ranks.
add_library(mortar_mpi_gtest_main STATIC common/mpi_gtest_main.cc)
target_link_libraries(mortar_mpi_gtest_main PUBLIC GTest::gtest MPI::MPI_CXX)

add_subdirectory(common)
add_subdirectory(mesh)
add_subdirectory(partition)
add_subdirectory(raycast)
add_subdirectory(accuracy)
add_subdirectory(client)
add_subdirectory(server)
add_subdirectory(deploy)
add_subdirectory(cluster)
add_subdirectory(architecture)
add_subdirectory(bench)
add_subdirectory(fuzz)
