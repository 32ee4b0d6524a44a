cmake_minimum_required(VERSION 3.25)
project(mortar VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(MORTAR_BUILD_TESTS "Build the test suite" ON)
option(MORTAR_WERROR "Treat warnings as errors" OFF)

# -Wno-restrict: GCC 12 reports false positives inside libstdc++ string concatenation (GCC PR105329).
add_compile_options(-Wall -Wextra -Wshadow -Wfloat-conversion -Wno-restrict)
if(MORTAR_WERROR)
  add_compile_options(-Werror)
endif()

find_package(MPI REQUIRED COMPONENTS CXX)
find_package(absl REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(embree 3 REQUIRED)

add_subdirectory(partition)
add_subdirectory(raycast)

if(MORTAR_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
