# Tests on a simulated cluster (label cluster): H hosts as network namespaces on this machine,
# Open MPI over TCP between them (tests/cluster/cluster.sh, docs/operations.md, A cluster on one
# machine). Each test runs inside cluster.sh, which makes the hosts, runs the test and removes
# everything it made; where namespaces cannot be made (not root, no iproute2) it exits 77 and
# CTest reports the test skipped, with the reason in its output. The hosts use one subnet, so
# these tests run one at a time (RESOURCE_LOCK).
# mortar_add_cluster_test(name hosts per_host [cluster.sh options]): tests/cluster/<name>_test.py.
function(mortar_add_cluster_test name hosts per_host)
  set(test cluster_${name}_h${hosts}x${per_host})
  add_test(NAME ${test}
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cluster.sh --hosts ${hosts}
                   --ranks-per-host ${per_host} ${ARGN}
                   -- ${MORTAR_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/cluster_${name}_test.py)
  set_tests_properties(${test} PROPERTIES
    ENVIRONMENT "${MORTAR_TEST_ENV};PYTHONDONTWRITEBYTECODE=1"
    SKIP_RETURN_CODE 77
    TIMEOUT 600
    LABELS cluster
    RESOURCE_LOCK mortar_cluster
    PROCESSORS 2)
endfunction()

foreach(per_host 1 2)
  mortar_add_cluster_test(partition 3 ${per_host})
  mortar_add_cluster_test(serve 3 ${per_host})
endforeach()
mortar_add_cluster_test(host_lost 3 1 --rate 5mbit)
