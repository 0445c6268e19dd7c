# elbowcal_library(NAME DIR [DEPS ...]): a library from DIR/src/*.cpp with public headers in
# DIR/include. With no .cpp yet it is an INTERFACE (header-only) library, so each folder can grow
# without touching the others' build files.
function(elbowcal_library name dir)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  file(GLOB_RECURSE _srcs CONFIGURE_DEPENDS "${dir}/src/*.cpp")
  if(_srcs)
    add_library(${name} STATIC ${_srcs})
    target_include_directories(${name} PUBLIC "${dir}/include")
    target_link_libraries(${name} PUBLIC ${ARG_DEPS})
  else()
    add_library(${name} INTERFACE)
    target_include_directories(${name} INTERFACE "${dir}/include")
    target_link_libraries(${name} INTERFACE ${ARG_DEPS})
  endif()
endfunction()
