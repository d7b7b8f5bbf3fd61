# proto: the dcm.v1 gRPC contract and a copy of grpc.health.v1 for clients.
# Generated C++ goes to ${CMAKE_CURRENT_BINARY_DIR}; include as
# "dcm/v1/dcm.pb.h", "dcm/v1/dcm.grpc.pb.h", "grpc/health/v1/health.grpc.pb.h".
set(_dcm_protos dcm/v1/dcm.proto grpc/health/v1/health.proto)
set(_dcm_proto_srcs)
foreach(_proto ${_dcm_protos})
  get_filename_component(_dir ${_proto} DIRECTORY)
  get_filename_component(_name ${_proto} NAME_WE)
  set(_out ${CMAKE_CURRENT_BINARY_DIR}/${_dir}/${_name})
  add_custom_command(
    OUTPUT ${_out}.pb.cc ${_out}.pb.h ${_out}.grpc.pb.cc ${_out}.grpc.pb.h
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${CMAKE_CURRENT_BINARY_DIR}
      --grpc_out=${CMAKE_CURRENT_BINARY_DIR}
      --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
      ${CMAKE_CURRENT_SOURCE_DIR}/${_proto}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${_proto} gRPC::grpc_cpp_plugin
    COMMENT "protoc ${_proto}")
  list(APPEND _dcm_proto_srcs ${_out}.pb.cc ${_out}.grpc.pb.cc)
endforeach()

add_library(dcm_proto ${_dcm_proto_srcs})
add_library(dcm::proto ALIAS dcm_proto)
# protoc's generated sources each define the same file-local tables.
set_target_properties(dcm_proto PROPERTIES UNITY_BUILD OFF)
target_include_directories(dcm_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(dcm_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
