# Compiles every schemas/*.schema.json into the binary, so `seereach`
# validates its inputs wherever it is installed, with the exact schemas it
# was built with. Call from the directory that defines the target (custom
# command outputs are only visible in their own directory).
function(seereach_embed_schemas target)
  file(GLOB schema_files CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/schemas/*.schema.json")
  set(out "${PROJECT_BINARY_DIR}/generated/embedded_schemas.cc")
  add_custom_command(
    OUTPUT "${out}"
    COMMAND "${CMAKE_COMMAND}" -DOUT=${out} -DSCHEMA_DIR=${PROJECT_SOURCE_DIR}/schemas
            -P "${PROJECT_SOURCE_DIR}/cmake/GenerateSchemas.cmake"
    DEPENDS ${schema_files} "${PROJECT_SOURCE_DIR}/cmake/GenerateSchemas.cmake"
    COMMENT "Embedding JSON schemas")
  target_sources(${target} PRIVATE "${out}")
endfunction()
