find_package(Catch2 2 REQUIRED)
include(Catch)

get_filename_component(DERMIS_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
set(DERMIS_SHARED_DATA "${DERMIS_SHARED_DATA}" CACHE PATH "The shared real meshes (../shared/data)")

add_executable(dermis_tests
  test_kernels.cpp
  test_formats.cpp
  test_skin.cpp
  test_skin_v2.cpp
  test_skin_positions.cpp
  test_connectivity.cpp
  test_tiles.cpp
  test_streams.cpp
  test_engine.cpp
  test_cli.cpp
  test_fit.cpp
  test_refine.cpp
  test_hierarchy.cpp
  test_render.cpp
  test_new_user.cpp
  test_fuzz_replay.cpp
  test_untrusted_sizes.cpp
  test_batch.cpp
  test_faults.cpp
  test_applications.cpp
  test_hole_fill.cpp
  support.cpp)
target_link_libraries(dermis_tests PRIVATE dermis_engine dermis_process dermis_warnings Catch2::Catch2WithMain nlohmann_json::nlohmann_json PkgConfig::ARCHIVE meshoptimizer::meshoptimizer)
target_compile_definitions(dermis_tests PRIVATE
  DERMIS_SHARED_DATA="${DERMIS_SHARED_DATA}"
  DERMIS_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data"
  DERMIS_BINARY="$<TARGET_FILE:dermis>")
add_dependencies(dermis_tests dermis)
catch_discover_tests(dermis_tests PROPERTIES TIMEOUT 600)
