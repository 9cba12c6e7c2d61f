# hybridgen 0.1.0: the generated tasks of this folder as one CMake package.
# Written by `hybridgen codegen` next to the task folders it generates; do not edit.
#
#   cmake -S <this folder> -B build [-DHYBRIDGEN_TASKS="panda;panda_rod"] [-DBUILD_SHARED_LIBS=ON]
#   cmake --build build && cmake --install build --prefix <prefix>
#
# Each task folder <task>/ (one with <task>.c, <task>.h and manifest.json) becomes the C99
# library target hybridgen::<task> (file libhybridgen_<task>, headers in
# include/hybridgen/<task>/, and share/hybridgen/<task>/ a copy of the task folder: manifest,
# sources and CasADi exports, loadable by hybridgen.runtime.load). A consumer writes
#
#   find_package(hybridgen REQUIRED COMPONENTS panda_rod)
#   target_link_libraries(app PRIVATE hybridgen::panda_rod)
#
# or, without CMake, `pkg-config --cflags --libs hybridgen_<task>` (lib/pkgconfig/).
# The generated C refuses -ffast-math and the flags that imply it (#error in <task>.c).
cmake_minimum_required(VERSION 3.16)
project(hybridgen VERSION 0.1.0 LANGUAGES C)
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(HYBRIDGEN_TASKS "" CACHE STRING
    "tasks to build (a ;-list of folder names; empty: every folder with a manifest.json)")
set(tasks ${HYBRIDGEN_TASKS})
if(NOT tasks)
  file(GLOB manifests RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}"
       "${CMAKE_CURRENT_SOURCE_DIR}/*/manifest.json")
  foreach(manifest IN LISTS manifests)
    get_filename_component(task "${manifest}" DIRECTORY)
    list(APPEND tasks "${task}")
  endforeach()
  list(SORT tasks)
endif()
if(NOT tasks)
  message(FATAL_ERROR "no task folder (<task>/manifest.json) in ${CMAKE_CURRENT_SOURCE_DIR}")
endif()

set(cmake_dir "${CMAKE_INSTALL_LIBDIR}/cmake/hybridgen")
foreach(task IN LISTS tasks)
  set(dir "${CMAKE_CURRENT_SOURCE_DIR}/${task}")
  foreach(file "${task}.c" "${task}.h" "${task}_casadi.h" manifest.json)
    if(NOT EXISTS "${dir}/${file}")
      message(FATAL_ERROR "HYBRIDGEN_TASKS: ${dir} has no ${file} (not a generated task)")
    endif()
  endforeach()
  add_library(${task} "${dir}/${task}.c")
  add_library(hybridgen::${task} ALIAS ${task})
  set_target_properties(${task} PROPERTIES
    OUTPUT_NAME hybridgen_${task} EXPORT_NAME ${task} C_STANDARD 99 C_STANDARD_REQUIRED ON
    C_EXTENSIONS OFF POSITION_INDEPENDENT_CODE ON VERSION ${PROJECT_VERSION})
  target_include_directories(${task} PUBLIC
    "$<BUILD_INTERFACE:${dir}>"
    "$<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/hybridgen/${task}>")
  if(UNIX)
    target_link_libraries(${task} PUBLIC m)
  endif()
  install(TARGETS ${task} EXPORT hybridgen_${task}
          ARCHIVE DESTINATION "${CMAKE_INSTALL_LIBDIR}"
          LIBRARY DESTINATION "${CMAKE_INSTALL_LIBDIR}"
          RUNTIME DESTINATION "${CMAKE_INSTALL_BINDIR}")
  install(FILES "${dir}/${task}.h" "${dir}/${task}_casadi.h"
          DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}/hybridgen/${task}")
  # the manifest, the sources and the CasADi exports: share/hybridgen/<task> is a task folder
  # that hybridgen.runtime.load() accepts (its digests cover every file)
  file(GLOB exports "${dir}/${task}_*.casadi")
  install(FILES "${dir}/manifest.json" "${dir}/manifest.sha256" "${dir}/${task}.c"
                "${dir}/${task}.h" "${dir}/${task}_casadi.h" ${exports}
          DESTINATION "${CMAKE_INSTALL_DATADIR}/hybridgen/${task}")
  install(EXPORT hybridgen_${task} NAMESPACE hybridgen:: FILE hybridgen_${task}.cmake
          DESTINATION "${cmake_dir}")
  # pkg-config, relocatable: the prefix is found from the .pc file's own folder.
  file(RELATIVE_PATH up "/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/")
  string(REGEX REPLACE "/$" "" up "${up}")
  set(libm "")
  if(UNIX)
    set(libm " -lm")
  endif()
  file(WRITE "${CMAKE_CURRENT_BINARY_DIR}/hybridgen_${task}.pc"
"prefix=\${pcfiledir}/${up}
libdir=\${prefix}/${CMAKE_INSTALL_LIBDIR}
includedir=\${prefix}/${CMAKE_INSTALL_INCLUDEDIR}/hybridgen/${task}

Name: hybridgen_${task}
Description: hybridgen generated C99 real-time core of task ${task}
Version: ${PROJECT_VERSION}
Cflags: -I\${includedir}
Libs: -L\${libdir} -lhybridgen_${task}${libm}
")
  install(FILES "${CMAKE_CURRENT_BINARY_DIR}/hybridgen_${task}.pc"
          DESTINATION "${CMAKE_INSTALL_LIBDIR}/pkgconfig")
endforeach()

# hybridgenConfig.cmake: each requested component (task) includes its targets file.
file(WRITE "${CMAKE_CURRENT_BINARY_DIR}/hybridgenConfig.cmake"
"# hybridgen ${PROJECT_VERSION}: find_package(hybridgen REQUIRED COMPONENTS <task> ...)
# defines hybridgen::<task> for each; without COMPONENTS every installed task.
set(hybridgen_TASKS \"${tasks}\")
set(_hybridgen_wanted \${hybridgen_FIND_COMPONENTS})
if(NOT _hybridgen_wanted)
  set(_hybridgen_wanted \${hybridgen_TASKS})
endif()
foreach(_hybridgen_task IN LISTS _hybridgen_wanted)
  if(EXISTS \"\${CMAKE_CURRENT_LIST_DIR}/hybridgen_\${_hybridgen_task}.cmake\")
    if(NOT TARGET hybridgen::\${_hybridgen_task})
      include(\"\${CMAKE_CURRENT_LIST_DIR}/hybridgen_\${_hybridgen_task}.cmake\")
    endif()
    set(hybridgen_\${_hybridgen_task}_FOUND TRUE)
  else()
    set(hybridgen_\${_hybridgen_task}_FOUND FALSE)
    if(hybridgen_FIND_REQUIRED_\${_hybridgen_task})
      set(hybridgen_FOUND FALSE)
      set(hybridgen_NOT_FOUND_MESSAGE
          \"hybridgen has no task '\${_hybridgen_task}' here (installed: \${hybridgen_TASKS})\")
    endif()
  endif()
endforeach()
unset(_hybridgen_task)
unset(_hybridgen_wanted)
")
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/hybridgenConfigVersion.cmake"
                                 COMPATIBILITY SameMinorVersion)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/hybridgenConfig.cmake"
              "${CMAKE_CURRENT_BINARY_DIR}/hybridgenConfigVersion.cmake"
        DESTINATION "${cmake_dir}")
