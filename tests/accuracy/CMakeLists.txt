# Speed against accuracy (issue 4): the scenes where tracing methods fail, every tracing mode
# measured on them against the f64 reference; the CTest assertions for the default mode. The
# benchmark that charts every mode is tests/bench/speed_accuracy.sh.
add_library(mortar_accuracy STATIC accuracy_scenes.cc accuracy_run.cc)
target_link_libraries(mortar_accuracy PUBLIC mortar_raycast_chunked_util)

mortar_add_gtest(NAME accuracy_failure_scenes_test SOURCES failure_scenes_test.cc
                 LIBS mortar_accuracy)
