# libFuzzer targets, one per reader: cmake -DDERMIS_FUZZ=ON with CXX=clang++ (scripts/fuzz.sh).
set(DERMIS_FUZZ_TARGETS ply obj stl drc skin detail landmarks manifest ledger)
# The two JSON readers outside formats/: the hierarchy manifest report checks and batch's ledger.
add_library(dermis_fuzz_json STATIC ${PROJECT_SOURCE_DIR}/engine/pictures/manifest.cpp ${PROJECT_SOURCE_DIR}/engine/batch/ledger.cpp
                                    ${PROJECT_SOURCE_DIR}/engine/batch/items.cpp)
target_include_directories(dermis_fuzz_json PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dermis_fuzz_json PUBLIC dermis_formats nlohmann_json::nlohmann_json PkgConfig::XXHASH PRIVATE dermis_warnings)
foreach(t ${DERMIS_FUZZ_TARGETS})
  add_executable(fuzz_${t} fuzz_${t}.cpp)
  target_link_libraries(fuzz_${t} PRIVATE dermis_formats dermis_fuzz_json dermis_warnings)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  list(APPEND DERMIS_FUZZ_EXECUTABLES fuzz_${t})
endforeach()
add_custom_target(fuzz_all DEPENDS ${DERMIS_FUZZ_EXECUTABLES})
