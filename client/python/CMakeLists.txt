# The Python client: protoc's Python and gRPC stubs of the API, generated into
# ${CMAKE_BINARY_DIR}/python with copies of mortar_client.py and example.py beside them, so that
# PYTHONPATH=build/python /usr/bin/python3 -c 'import mortar_client' works after a normal build.
# From Debian's protobuf-compiler-grpc, like protoc's C++ plugin.
find_program(MORTAR_GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)

set(MORTAR_PYTHON_OUT ${CMAKE_BINARY_DIR}/python)
set(proto_dir ${PROJECT_SOURCE_DIR}/proto)
file(MAKE_DIRECTORY ${MORTAR_PYTHON_OUT})

set(mortar_proto ${proto_dir}/mortar/v1/mortar.proto)
add_custom_command(
  OUTPUT ${MORTAR_PYTHON_OUT}/mortar/v1/mortar_pb2.py
         ${MORTAR_PYTHON_OUT}/mortar/v1/mortar_pb2_grpc.py
  COMMAND protobuf::protoc
    --proto_path=${proto_dir}
    --python_out=${MORTAR_PYTHON_OUT}
    --grpc_python_out=${MORTAR_PYTHON_OUT}
    --plugin=protoc-gen-grpc_python=${MORTAR_GRPC_PYTHON_PLUGIN}
    ${mortar_proto}
  DEPENDS ${mortar_proto} protobuf::protoc
  COMMENT "protoc (Python) mortar/v1/mortar.proto"
  VERBATIM)

# Messages only: a health_pb2_grpc.py could not be imported, as the installed grpc package owns
# the name grpc (mortar_client.py loads health_pb2.py from its file and makes the call itself).
set(health_proto ${proto_dir}/grpc/health/v1/health.proto)
add_custom_command(
  OUTPUT ${MORTAR_PYTHON_OUT}/grpc/health/v1/health_pb2.py
  COMMAND protobuf::protoc
    --proto_path=${proto_dir}
    --python_out=${MORTAR_PYTHON_OUT}
    ${health_proto}
  DEPENDS ${health_proto} protobuf::protoc
  COMMENT "protoc (Python) grpc/health/v1/health.proto"
  VERBATIM)

set(copies)
foreach(script mortar_client.py example.py lidar_scan.py)
  add_custom_command(
    OUTPUT ${MORTAR_PYTHON_OUT}/${script}
    COMMAND ${CMAKE_COMMAND} -E copy
      ${CMAKE_CURRENT_SOURCE_DIR}/${script} ${MORTAR_PYTHON_OUT}/${script}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${script}
    VERBATIM)
  list(APPEND copies ${MORTAR_PYTHON_OUT}/${script})
endforeach()

add_custom_target(mortar_python ALL DEPENDS
  ${MORTAR_PYTHON_OUT}/mortar/v1/mortar_pb2.py
  ${MORTAR_PYTHON_OUT}/mortar/v1/mortar_pb2_grpc.py
  ${MORTAR_PYTHON_OUT}/grpc/health/v1/health_pb2.py
  ${copies})
# Where the tests find the module and the stubs.
set_target_properties(mortar_python PROPERTIES MORTAR_PYTHON_DIR ${MORTAR_PYTHON_OUT})
