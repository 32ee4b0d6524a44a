# Tests on a simulated cluster (label cluster): H hosts as network namespaces on this machine,
# Open MPI over TCP between them (tests/cluster/cluster.sh, docs/operations.md, A cluster on one
# machine). Each test runs inside cluster.sh, which makes the hosts, runs the test and removes
# everything it made; where namespaces cannot be made (not root, no iproute2) it exits 77 and
# CTest reports the test skipped, with the reason in its output. The hosts use one subnet, so
# these tests run one at a time (RESOURCE_LOCK).
#
# mortar_add_cluster_test(SCRIPT s HOSTS h PER_HOST r [NAME n] [OPTIONS cluster.sh options...]
#                         [ARGS test arguments...]): cluster_<n or s>_h<h>x<r>, running
# tests/cluster/cluster_<s>_test.py.
function(mortar_add_cluster_test)
  cmake_parse_arguments(ARG "" "SCRIPT;HOSTS;PER_HOST;NAME" "OPTIONS;ARGS" ${ARGN})
  if(NOT ARG_NAME)
    set(ARG_NAME ${ARG_SCRIPT})
  endif()
  set(test cluster_${ARG_NAME}_h${ARG_HOSTS}x${ARG_PER_HOST})
  add_test(NAME ${test}
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cluster.sh --hosts ${ARG_HOSTS}
                   --ranks-per-host ${ARG_PER_HOST} ${ARG_OPTIONS}
                   -- ${MORTAR_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/cluster_${ARG_SCRIPT}_test.py
                   ${ARG_ARGS})
  set_tests_properties(${test} PROPERTIES
    ENVIRONMENT "${MORTAR_TEST_ENV};PYTHONDONTWRITEBYTECODE=1"
    SKIP_RETURN_CODE 77
    TIMEOUT 600
    LABELS cluster
    RESOURCE_LOCK mortar_cluster
    PROCESSORS 2)
endfunction()

foreach(per_host 1 2)
  mortar_add_cluster_test(SCRIPT partition HOSTS 3 PER_HOST ${per_host})
  mortar_add_cluster_test(SCRIPT serve HOSTS 3 PER_HOST ${per_host})
  # The chunk cache at one path that is each host's own disk.
  mortar_add_cluster_test(SCRIPT serve NAME serve_own_disks HOSTS 3 PER_HOST ${per_host}
                          OPTIONS --per-host-disk)
endforeach()
# A host's link cut mid-stream, under each supervisor's restart loop; the links limited so that
# the stream lasts until the cut.
foreach(supervisor slurm systemd)
  mortar_add_cluster_test(SCRIPT host_lost NAME host_lost_${supervisor} HOSTS 3 PER_HOST 1
                          OPTIONS --rate 5mbit ARGS ${supervisor})
endforeach()
# Rank 0's own host cut off: only the client's keepalive can tell it.
mortar_add_cluster_test(SCRIPT gateway_lost HOSTS 3 PER_HOST 1 OPTIONS --rate 5mbit)
