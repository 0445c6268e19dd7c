# firmware/: elbowd wires hal/, drivers/ and core/ together.
# elbowcal_firmware: everything in firmware/src except main.cpp, so host_tests can link and test the
# ring, the pairing, the config parser and the daemon loop without a board.
find_package(tomlplusplus QUIET)
if(tomlplusplus_FOUND)
  set(ELBOWCAL_TOML_TARGET tomlplusplus::tomlplusplus)
else()
  pkg_check_modules(TOMLPP REQUIRED IMPORTED_TARGET tomlplusplus)
  set(ELBOWCAL_TOML_TARGET PkgConfig::TOMLPP)
endif()

# The live web view's HTTP server (docs/live-view.md): Debian's libmicrohttpd.
pkg_check_modules(MICROHTTPD REQUIRED IMPORTED_TARGET libmicrohttpd)

file(GLOB_RECURSE _fw_srcs CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
list(FILTER _fw_srcs EXCLUDE REGEX "/main\\.cpp$")
set(_fw_deps elbowcal_core elbowcal_hal elbowcal_drivers elbowcal_sim elbowcal_recording
             ${ELBOWCAL_TOML_TARGET} PkgConfig::MICROHTTPD Threads::Threads)
add_library(elbowcal_firmware STATIC ${_fw_srcs})
target_include_directories(elbowcal_firmware PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_link_libraries(elbowcal_firmware PUBLIC ${_fw_deps})

if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/src/main.cpp")
  add_executable(elbowd "${CMAKE_CURRENT_SOURCE_DIR}/src/main.cpp")
  target_link_libraries(elbowd PRIVATE elbowcal_firmware)
  install(TARGETS elbowd RUNTIME DESTINATION bin)
endif()

# The live view's page (firmware/web): installed to share/elbowcal/web, which elbowd finds next to
# its own bin/ (../share/elbowcal/web); in the build tree it is copied to <elbowd's dir>/web.
file(GLOB _web_files CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/web/*")
set(_web_copies "")
foreach(_f IN LISTS _web_files)
  get_filename_component(_name "${_f}" NAME)
  add_custom_command(OUTPUT "${CMAKE_CURRENT_BINARY_DIR}/web/${_name}"
                     COMMAND "${CMAKE_COMMAND}" -E copy_if_different "${_f}" "${CMAKE_CURRENT_BINARY_DIR}/web/${_name}"
                     DEPENDS "${_f}" VERBATIM)
  list(APPEND _web_copies "${CMAKE_CURRENT_BINARY_DIR}/web/${_name}")
endforeach()
add_custom_target(elbowd_web ALL DEPENDS ${_web_copies})
if(TARGET elbowd)
  add_dependencies(elbowd elbowd_web)
endif()
install(FILES ${_web_files} DESTINATION share/elbowcal/web)

# Deployment files (firmware/deploy): unit, udev rule, sysusers entry, default config. The config
# goes to /etc/elbowd (CMAKE_INSTALL_FULL_SYSCONFDIR is /etc for the /usr prefix); packaging marks it
# as a conffile.
include(GNUInstallDirs)
set(_deploy "${CMAKE_CURRENT_SOURCE_DIR}/deploy")
install(FILES "${_deploy}/elbowd.service" DESTINATION lib/systemd/system)
install(FILES "${_deploy}/60-elbowcal.rules" DESTINATION lib/udev/rules.d)
install(FILES "${_deploy}/elbowd.sysusers" DESTINATION lib/sysusers.d RENAME elbowd.conf)
install(FILES "${_deploy}/elbowd.toml" DESTINATION "${CMAKE_INSTALL_FULL_SYSCONFDIR}/elbowd")

# The end-to-end test runs the elbowd and elbow-replay binaries: building it builds them too.
# (host_tests/ is configured after this directory, hence the deferred call at the end of the project.)
function(elbowcal_firmware_test_dependencies)
  if(TARGET test_firmware_e2e AND TARGET elbowd)
    add_dependencies(test_firmware_e2e elbowd)
    if(TARGET elbow-replay)
      add_dependencies(test_firmware_e2e elbow-replay)
    endif()
  endif()
endfunction()
cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL elbowcal_firmware_test_dependencies)
