# The same example with CMake:
#   cmake -S examples/embed -B build/embed -DTASK=panda && cmake --build build/embed
cmake_minimum_required(VERSION 3.16)
project(hybridgen_embed C)

set(TASK panda CACHE STRING "generated task to embed (folder name in generated/)")
set(GEN "${CMAKE_CURRENT_SOURCE_DIR}/../../generated/${TASK}" CACHE PATH "generated task folder")

string(TOUPPER "${TASK}" TASK_UPPER)
add_executable(embed_${TASK} main.c "${GEN}/${TASK}.c")
target_include_directories(embed_${TASK} PRIVATE "${GEN}")
target_compile_definitions(embed_${TASK} PRIVATE "TASK=${TASK}" "TASK_UPPER=${TASK_UPPER}"
                           "TASK_HEADER=\"${TASK}.h\"")
set_target_properties(embed_${TASK} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON
                                                C_EXTENSIONS OFF)
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(embed_${TASK} PRIVATE -pedantic -Wall -Wextra -Werror)
endif()
target_link_libraries(embed_${TASK} PRIVATE m)
