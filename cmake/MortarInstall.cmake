# What `cmake --install build --prefix P` puts under P (GNUInstallDirs):
#   bin/                        mortar-mesh, mortar-partition, mortard, mortar-query
#   include/mortar/             the client's public headers: client/, common/ (those client.h
#                               needs) and v1/ (the generated API)
#   lib/                        libmortar_client.a and what it links (libmortar_common.a,
#                               libmortar_proto.a)
#   lib/cmake/Mortar/           the CMake package: find_package(Mortar CONFIG), Mortar::client
#   lib/systemd/system/         mortard.service, naming the installed paths
#   libexec/mortar/             mortard-run.sh, mortard-stop.sh: the unit's ExecStart, ExecStop
#   share/mortar/               mortar.toml, hostfile.example, slurm/mortard.sbatch, proto/
#   share/doc/mortar/           README.md
# The Python client installs with pip instead (client/python/pyproject.toml).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

install(TARGETS mortar-mesh mortar-partition mortard mortar_query
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# --- The client library as a CMake package ---------------------------------------------------
# Static archives, as in the tree: nothing to find at run time under a private prefix (no RPATH,
# no ldconfig), and the installed tools need no Mortar library at all. Mortar::client names the
# two archives it links (Mortar::common, Mortar::proto) and the Debian packages' targets behind
# them, so an outside project needs neither MPI nor Embree. They are compiled as the tree compiles
# them (-fPIE, Debian GCC's default, which a shared library cannot link); to link the client into
# a shared library, configure with -DCMAKE_POSITION_INDEPENDENT_CODE=ON.
set(mortar_exported mortar_client mortar_common mortar_proto)
set_target_properties(mortar_client PROPERTIES EXPORT_NAME client)
set_target_properties(mortar_common PROPERTIES EXPORT_NAME common)
set_target_properties(mortar_proto PROPERTIES EXPORT_NAME proto)
install(TARGETS ${mortar_exported} EXPORT MortarTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

# The public headers: client.h and every project header it includes, transitively. In the tree
# they include each other by room ("common/ray.h", the rooms' style); installed, everything sits
# under include/mortar/, so an outside project puts only include/ on its path and writes
# <mortar/client/client.h>. The build copies them into build/include/mortar/ with those includes
# prefixed, and fails when one of them includes a project header missing from this list.
set(MORTAR_PUBLIC_HEADERS
  client/client.h
  client/facet_cursor.h
  client/ray_files.h
  common/camera.h
  common/hit_fields.h
  common/ray.h)
set(MORTAR_GENERATED_HEADERS mortar/v1/mortar.pb.h mortar/v1/mortar.grpc.pb.h)
set(mortar_staged_include ${CMAKE_BINARY_DIR}/include)
set(mortar_staged)
set(mortar_header_sources)
foreach(h IN LISTS MORTAR_PUBLIC_HEADERS)
  list(APPEND mortar_staged ${mortar_staged_include}/mortar/${h})
  list(APPEND mortar_header_sources ${PROJECT_SOURCE_DIR}/${h})
endforeach()
string(REPLACE ";" "|" headers_arg "${MORTAR_PUBLIC_HEADERS}")
string(REPLACE ";" "|" generated_arg "${MORTAR_GENERATED_HEADERS}")
add_custom_command(
  OUTPUT ${mortar_staged}
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUT_DIR=${mortar_staged_include}
          -DHEADERS=${headers_arg} -DGENERATED=${generated_arg}
          -P ${CMAKE_CURRENT_LIST_DIR}/stage_public_headers.cmake
  DEPENDS ${mortar_header_sources} ${CMAKE_CURRENT_LIST_DIR}/stage_public_headers.cmake
  COMMENT "Public headers into include/mortar/"
  VERBATIM)
add_custom_target(mortar_public_headers ALL DEPENDS ${mortar_staged})
foreach(h IN LISTS MORTAR_PUBLIC_HEADERS)
  get_filename_component(room ${h} DIRECTORY)
  install(FILES ${mortar_staged_include}/mortar/${h}
          DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/mortar/${room})
endforeach()
get_target_property(mortar_proto_out mortar_proto MORTAR_PROTO_OUT)
install(FILES ${mortar_proto_out}/mortar/v1/mortar.pb.h
              ${mortar_proto_out}/mortar/v1/mortar.grpc.pb.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/mortar/v1)

set(mortar_cmake_dir ${CMAKE_INSTALL_LIBDIR}/cmake/Mortar)
install(EXPORT MortarTargets NAMESPACE Mortar:: DESTINATION ${mortar_cmake_dir})
configure_package_config_file(${CMAKE_CURRENT_LIST_DIR}/MortarConfig.cmake.in
  ${CMAKE_BINARY_DIR}/MortarConfig.cmake INSTALL_DESTINATION ${mortar_cmake_dir})
# 0.x: a minor release may change the API, so only the same minor version matches.
write_basic_package_version_file(${CMAKE_BINARY_DIR}/MortarConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/MortarConfig.cmake ${CMAKE_BINARY_DIR}/MortarConfigVersion.cmake
        DESTINATION ${mortar_cmake_dir})

# --- Data: the API's proto files, the example settings, the README ---------------------------
install(FILES ${PROJECT_SOURCE_DIR}/proto/mortar/v1/mortar.proto
        DESTINATION ${CMAKE_INSTALL_DATADIR}/mortar/proto/mortar/v1)
install(FILES ${PROJECT_SOURCE_DIR}/proto/grpc/health/v1/health.proto
        DESTINATION ${CMAKE_INSTALL_DATADIR}/mortar/proto/grpc/health/v1)
install(FILES ${PROJECT_SOURCE_DIR}/deploy/mortar.toml ${PROJECT_SOURCE_DIR}/deploy/hostfile.example
        DESTINATION ${CMAKE_INSTALL_DATADIR}/mortar)
install(FILES ${PROJECT_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})

# --- systemd and Slurm ------------------------------------------------------------------------
# deploy/ holds them as a checkout at /opt/mortar runs them (and as the deploy tests run them);
# the installed copies name the installed paths instead, which are known only at install time
# (cmake --install --prefix), so a script writes them then (install_deploy_files.cmake).
# lib/systemd/system, not the multiarch libdir: under /usr/local that is a folder systemd reads.
set(MORTAR_INSTALL_SYSTEMD_UNITDIR lib/systemd/system CACHE STRING
    "Where mortard.service goes, relative to the install prefix (or absolute)")
install(PROGRAMS ${PROJECT_SOURCE_DIR}/deploy/systemd/mortard-run.sh
                 ${PROJECT_SOURCE_DIR}/deploy/systemd/mortard-stop.sh
        DESTINATION ${CMAKE_INSTALL_LIBEXECDIR}/mortar)
install(CODE "
  set(MORTAR_DEPLOY_SOURCE \"${PROJECT_SOURCE_DIR}/deploy\")
  set(MORTAR_DEPLOY_STAGING \"${CMAKE_BINARY_DIR}/deploy-staging\")
  set(MORTAR_BINDIR \"${CMAKE_INSTALL_BINDIR}\")
  set(MORTAR_LIBEXECDIR \"${CMAKE_INSTALL_LIBEXECDIR}\")
  set(MORTAR_DATADIR \"${CMAKE_INSTALL_DATADIR}\")
  set(MORTAR_DOCDIR \"${CMAKE_INSTALL_DOCDIR}\")
  set(MORTAR_UNITDIR \"${MORTAR_INSTALL_SYSTEMD_UNITDIR}\")")
install(SCRIPT ${CMAKE_CURRENT_LIST_DIR}/install_deploy_files.cmake)
