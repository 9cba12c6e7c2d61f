# The same examples with CMake:
#   cmake -S examples/embed -B build/embed -DTASK=panda_rod && cmake --build build/embed
# builds embed_<task> (main.c) and, when the task's header declares contact, force_loop and
# decoupled_control, tick_<task> (rod_loop.c). TICK=ON forces the tick (a task without those
# functions then stops at an #error), TICK=OFF leaves it out. fused_<task> (fused_loop.c, the
# same tick as one tick_000_pd call) is built when the header declares tick_000_pd.
cmake_minimum_required(VERSION 3.16)
project(hybridgen_embed C)

set(TASK panda CACHE STRING "generated task to embed (folder name in generated/)")
set(GEN "" CACHE PATH "generated task folder (empty: ../../generated/<TASK>)")
set(TICK AUTO CACHE STRING "build tick_<task> (rod_loop.c): AUTO, ON or OFF")
set_property(CACHE TICK PROPERTY STRINGS AUTO ON OFF)

if(GEN)
  set(gen_dir "${GEN}")
else()
  set(gen_dir "${CMAKE_CURRENT_SOURCE_DIR}/../../generated/${TASK}")
endif()
if(NOT EXISTS "${gen_dir}/${TASK}.h" OR NOT EXISTS "${gen_dir}/${TASK}.c")
  message(FATAL_ERROR "${gen_dir} has no ${TASK}.h and ${TASK}.c: generate the task first "
                      "(make codegen, or python -m hybridgen codegen tasks/${TASK}.toml)")
endif()
string(TOUPPER "${TASK}" TASK_UPPER)

function(embed_program target source)
  add_executable(${target} ${source} "${gen_dir}/${TASK}.c")
  target_include_directories(${target} PRIVATE "${gen_dir}")
  target_compile_definitions(${target} PRIVATE "TASK=${TASK}" "TASK_UPPER=${TASK_UPPER}")
  set_target_properties(${target} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON
                                             C_EXTENSIONS OFF)
  if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${target} PRIVATE -pedantic -Wall -Wextra -Werror)
  endif()
  target_link_libraries(${target} PRIVATE m)
endfunction()

embed_program(embed_${TASK} main.c)

if(TICK STREQUAL "AUTO")
  file(STRINGS "${gen_dir}/${TASK}.h" tick_ports
       REGEX "#define ${TASK_UPPER}_(CONTACT|FORCE_LOOP|DECOUPLED_CONTROL)_AVAILABLE ")
  list(LENGTH tick_ports n_tick_ports)
  if(n_tick_ports EQUAL 3)
    set(build_tick ON)
  else()
    set(build_tick OFF)
    message(STATUS "${TASK} lacks contact, force_loop or decoupled_control: no tick_${TASK}")
  endif()
else()
  set(build_tick ${TICK})
endif()
if(build_tick)
  embed_program(tick_${TASK} rod_loop.c)
endif()
file(STRINGS "${gen_dir}/${TASK}.h" fused_port REGEX "#define ${TASK_UPPER}_TICK_000_PD_AVAILABLE ")
if(fused_port)
  embed_program(fused_${TASK} fused_loop.c)
endif()
