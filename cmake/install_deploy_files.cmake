# Part of `cmake --install` (cmake/MortarInstall.cmake sets the MORTAR_* variables first): writes
# the installed copies of deploy/systemd/mortard.service and deploy/slurm/mortard.sbatch. Those
# in deploy/ name a checkout's paths (/opt/mortar/build/bin, $MORTAR_HOME/deploy/mortar.toml);
# each such passage is replaced here by the installed path under CMAKE_INSTALL_PREFIX, which is
# known only now (--prefix). Every passage must be found, and the copy must keep no checkout path,
# so that a change to either file fails the install instead of shipping a stale path.

# cmake_install.cmake runs with CMake's oldest policies; this file wants today's (CMP0007: lists
# keep empty elements, as the table's empty replacements are).
cmake_policy(PUSH)
cmake_policy(VERSION 3.25)

# The absolute form of an install folder (GNUInstallDirs' relative default, or an absolute one).
function(mortar_full_dir out dir)
  if(IS_ABSOLUTE "${dir}")
    set(${out} "${dir}" PARENT_SCOPE)
  else()
    set(${out} "${CMAKE_INSTALL_PREFIX}/${dir}" PARENT_SCOPE)
  endif()
endfunction()

# mortar_installed_copy(SOURCE rel DESTINATION dir [PROGRAM] FORBID strings... REPLACE old new ...)
function(mortar_installed_copy)
  cmake_parse_arguments(PARSE_ARGV 0 ARG "PROGRAM" "SOURCE;DESTINATION" "FORBID;REPLACE")
  file(READ "${MORTAR_DEPLOY_SOURCE}/${ARG_SOURCE}" text)
  list(LENGTH ARG_REPLACE n)
  math(EXPR last "${n} - 1")
  # Two passes, through placeholders, so that an installed path which happens to contain a
  # checkout path (a prefix of /opt/mortar) is not taken for a leftover.
  foreach(k RANGE 0 ${last} 2)
    math(EXPR v "${k} + 1")
    list(GET ARG_REPLACE ${k} old)
    string(FIND "${text}" "${old}" at)
    if(at EQUAL -1)
      message(FATAL_ERROR "deploy/${ARG_SOURCE} no longer contains\n  ${old}\nwhich "
                          "cmake/install_deploy_files.cmake replaces by its installed path: "
                          "update the table there")
    endif()
    string(REPLACE "${old}" "@MORTAR_INSTALLED_${k}@" text "${text}")
  endforeach()
  foreach(left IN LISTS ARG_FORBID)
    string(FIND "${text}" "${left}" at)
    if(NOT at EQUAL -1)
      string(SUBSTRING "${text}" ${at} 60 context)
      message(FATAL_ERROR "deploy/${ARG_SOURCE} names '${left}' where "
                          "cmake/install_deploy_files.cmake does not know its installed path: "
                          "${context}...")
    endif()
  endforeach()
  foreach(k RANGE 0 ${last} 2)
    math(EXPR v "${k} + 1")
    list(GET ARG_REPLACE ${v} new)
    string(REPLACE "@MORTAR_INSTALLED_${k}@" "${new}" text "${text}")
  endforeach()
  # Staged per prefix, so that two installs to different prefixes never share a file.
  string(MD5 key "${CMAKE_INSTALL_PREFIX}")
  get_filename_component(name "${ARG_SOURCE}" NAME)
  set(staged "${MORTAR_DEPLOY_STAGING}/${key}/${name}")
  file(WRITE "${staged}" "${text}")
  if(ARG_PROGRAM)
    set(permissions PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE
                                WORLD_READ WORLD_EXECUTE)
  else()
    set(permissions PERMISSIONS OWNER_READ OWNER_WRITE GROUP_READ WORLD_READ)
  endif()
  file(INSTALL DESTINATION "${ARG_DESTINATION}" TYPE FILE ${permissions} FILES "${staged}")
endfunction()

if(NOT CMAKE_INSTALL_COMPONENT OR CMAKE_INSTALL_COMPONENT STREQUAL "Unspecified")
  mortar_full_dir(bindir "${MORTAR_BINDIR}")
  mortar_full_dir(libexecdir "${MORTAR_LIBEXECDIR}")
  mortar_full_dir(datadir "${MORTAR_DATADIR}")
  mortar_full_dir(docdir "${MORTAR_DOCDIR}")
  mortar_full_dir(unitdir "${MORTAR_UNITDIR}")
  if("${bindir}${libexecdir}${datadir}${docdir}" MATCHES "[ \t\n\"'\\\\%$]")
    message(FATAL_ERROR "mortard.service cannot name install paths with spaces, quotes, % or $: "
                        "install under another prefix (${CMAKE_INSTALL_PREFIX})")
  endif()

  mortar_installed_copy(SOURCE systemd/mortard.service DESTINATION "${unitdir}"
    FORBID /opt/mortar
    REPLACE
      "(the checkout built with deploy/build.sh at /opt/mortar; see README, Deployment)"
      "(as `cmake --install` put Mortar under ${CMAKE_INSTALL_PREFIX}; see README, Deployment)"
      "/opt/mortar/deploy/mortar.toml" "${datadir}/mortar/mortar.toml"
      "/opt/mortar/deploy/systemd/mortard.service" "${unitdir}/mortard.service"
      "file:///opt/mortar/README.md" "file://${docdir}/README.md"
      "MORTAR_BIN=/opt/mortar/build/bin" "MORTAR_BIN=${bindir}"
      "/opt/mortar/deploy/systemd/mortard-run.sh" "${libexecdir}/mortar/mortard-run.sh"
      "/opt/mortar/deploy/systemd/mortard-stop.sh" "${libexecdir}/mortar/mortard-stop.sh")

  mortar_installed_copy(SOURCE slurm/mortard.sbatch DESTINATION "${datadir}/mortar/slurm" PROGRAM
    FORBID MORTAR_HOME $home build/bin deploy/
    REPLACE
      "cd /shared/mortar && sbatch --nodes=4 deploy/slurm/mortard.sbatch"
      "sbatch --nodes=4 ${datadir}/mortar/slurm/mortard.sbatch"
      "#   build/bin/mortar-query" "#   ${bindir}/mortar-query"
      "Submit from (or point MORTAR_HOME\n# at) a built checkout on storage every node mounts"
      "Every node needs this installation\n# (${CMAKE_INSTALL_PREFIX}), mounted"
      "#   MORTAR_HOME          the checkout (default: the directory sbatch ran in)\n" ""
      "its binaries (default: $MORTAR_HOME/build/bin)" "the binaries (default: ${bindir})"
      "(default: $MORTAR_HOME/deploy/mortar.toml)" "(default: ${datadir}/mortar/mortar.toml)"
      "home=\${MORTAR_HOME:-$submit_dir}\n" ""
      "bin=\${MORTAR_BIN:-$home/build/bin}" "bin=\${MORTAR_BIN:-${bindir}}"
      "config=\${MORTAR_CONFIG:-$home/deploy/mortar.toml}"
      "config=\${MORTAR_CONFIG:-${datadir}/mortar/mortar.toml}")
endif()
cmake_policy(POP)
