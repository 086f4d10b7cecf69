# An out-of-tree consumer of an installed control-itra (make test-install):
#   cmake -S tests/install -B build/consumers -DCMAKE_PREFIX_PATH=<prefix>
cmake_minimum_required(VERSION 3.16)
project(citra_consumers C CXX)

find_package(citra 0.1 REQUIRED)
message(STATUS "control-itra ${citra_VERSION} from ${citra_LIBRARY_DIR}")

add_executable(consumer_c consumer.c)
set_property(TARGET consumer_c PROPERTY C_STANDARD 11)
target_link_libraries(consumer_c PRIVATE citra::citra)

add_executable(consumer_cpp consumer.cpp)
set_property(TARGET consumer_cpp PROPERTY CXX_STANDARD 17)
target_link_libraries(consumer_cpp PRIVATE citra::citra)

# The static library: ONNX Runtime is found through CITRA_ONNXRUNTIME at run time.
add_executable(consumer_c_static consumer.c)
set_property(TARGET consumer_c_static PROPERTY C_STANDARD 11)
target_link_libraries(consumer_c_static PRIVATE citra::citra_static)

# Installed tree outside the system paths: let the programs find libcitra.so.
set_target_properties(consumer_c consumer_cpp PROPERTIES BUILD_RPATH "${citra_LIBRARY_DIR}")
