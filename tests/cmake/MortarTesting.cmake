# Test registration helpers. Every test runs through CTest; MPI tests run at several rank counts.
include(GoogleTest)
find_package(GTest REQUIRED)

set(MORTAR_MPIEXEC_FLAGS --oversubscribe --bind-to none CACHE STRING "Extra mpiexec flags")
set(MORTAR_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH "The project's shared/ folder")
set(MORTAR_PYTHON /usr/bin/python3 CACHE FILEPATH "Debian's python3 with numpy")

# Environment every test gets: Open MPI may run as root in CI and oversubscribe two cores. The
# mpiexec flags go space-separated: a ';' would split them into entries of the ENVIRONMENT list
# (so that the tests' mpiexec once got --oversubscribe alone, and bound every rank to a core).
string(REPLACE ";" " " mortar_mpiexec_flags_env "${MORTAR_MPIEXEC_FLAGS}")
set(MORTAR_TEST_ENV
  OMPI_ALLOW_RUN_AS_ROOT=1
  OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
  OMPI_MCA_rmaps_base_oversubscribe=1
  MORTAR_BIN_DIR=${CMAKE_BINARY_DIR}/bin
  MORTAR_SOURCE_DIR=${PROJECT_SOURCE_DIR}
  MORTAR_SHARED_DIR=${MORTAR_SHARED_DIR}
  MORTAR_PYTHON=${MORTAR_PYTHON}
  MORTAR_MPIEXEC=${MPIEXEC_EXECUTABLE}
  "MORTAR_MPIEXEC_FLAGS=${mortar_mpiexec_flags_env}")

# mortar_add_gtest(NAME name SOURCES ... [LIBS ...]): a plain GoogleTest binary, one CTest test
# per test case.
function(mortar_add_gtest)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;LIBS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SOURCES})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_LIBS} mortar_test_support GTest::gtest_main)
  # gtest_discover_tests keeps only the first entry of a list-valued ENVIRONMENT, so the paths the
  # tests need are compiled into mortar_test_support instead (tests/CMakeLists.txt).
  gtest_discover_tests(${ARG_NAME} PROPERTIES TIMEOUT 300 DISCOVERY_TIMEOUT 60)
endfunction()

# mortar_add_mpi_test(NAME name TARGET target NP 1 2 3 4 [DRIVER] [ARGS ...]
#                     [FIXTURES_REQUIRED ...] [TIMEOUT s]):
# registers name_np<K> for each K. Without DRIVER the target runs under mpiexec -n K (a GoogleTest
# binary with the MPI main); with DRIVER it runs alone with MORTAR_TEST_NP=K and starts mpiexec
# itself (end-to-end tests of the MPI tools).
function(mortar_add_mpi_test)
  cmake_parse_arguments(ARG "DRIVER" "NAME;TARGET;TIMEOUT" "NP;ARGS;FIXTURES_REQUIRED" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 600)
  endif()
  foreach(np IN LISTS ARG_NP)
    set(test ${ARG_NAME}_np${np})
    if(ARG_DRIVER)
      add_test(NAME ${test} COMMAND $<TARGET_FILE:${ARG_TARGET}> ${ARG_ARGS})
    else()
      add_test(NAME ${test}
               COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${np} ${MORTAR_MPIEXEC_FLAGS}
                       $<TARGET_FILE:${ARG_TARGET}> ${ARG_ARGS})
    endif()
    set_tests_properties(${test} PROPERTIES
      ENVIRONMENT "${MORTAR_TEST_ENV};MORTAR_TEST_NP=${np}"
      TIMEOUT ${ARG_TIMEOUT}
      PROCESSORS ${np}
      LABELS mpi)
    if(ARG_FIXTURES_REQUIRED)
      set_tests_properties(${test} PROPERTIES FIXTURES_REQUIRED "${ARG_FIXTURES_REQUIRED}")
    endif()
  endforeach()
endfunction()
