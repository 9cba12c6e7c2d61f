# A program that uses an installed hybridgen task through find_package, in C and in C++:
#   cmake -S generated -B build/gen && cmake --build build/gen
#   cmake --install build/gen --prefix /opt/hybridgen
#   cmake -S examples/cmake_consumer -B build/consumer -DCMAKE_PREFIX_PATH=/opt/hybridgen
#   cmake --build build/consumer && build/consumer/consumer_c && build/consumer/consumer_cxx
# (tests/test_cmake_package.py runs exactly this with the task panda).
cmake_minimum_required(VERSION 3.16)
project(hybridgen_consumer C CXX)

find_package(hybridgen 0.1 REQUIRED COMPONENTS panda)

add_executable(consumer_c main.c)
set_target_properties(consumer_c PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
target_link_libraries(consumer_c PRIVATE hybridgen::panda)

add_executable(consumer_cxx main.cpp)
set_target_properties(consumer_cxx PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
target_link_libraries(consumer_cxx PRIVATE hybridgen::panda)

if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(consumer_c PRIVATE -pedantic -Wall -Wextra -Werror)
  target_compile_options(consumer_cxx PRIVATE -pedantic -Wall -Wextra -Werror)
endif()
