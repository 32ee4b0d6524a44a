include(cmake/MortarTesting.cmake)

# Helpers shared by the tests: subprocesses, temporary directories, small mesh writers.
add_library(mortar_test_support STATIC
  common/test_support.cc
)
target_include_directories(mortar_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mortar_test_support PUBLIC mortar_partition GTest::gtest)

add_subdirectory(partition)
add_subdirectory(raycast)
add_subdirectory(bench)
