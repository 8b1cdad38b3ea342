# The layering rule (docs/design.md §5): every seereach library links only
# libraries at or below its own level. Levels, lowest first:
set(SEEREACH_LAYERS core io policy reconstruction labeling sim planner dataset trainer policy_export experiment batch pipeline)
# A library's level is its target property SEEREACH_LAYER when set
# (seereach_set_layer), else the name of the top-level folder that defines
# it. Libraries defined under tests/, bench/ and fuzz/ are not checked: a
# test may link whatever it tests.
#
# seereach_check_layering() runs at the end of the top-level CMakeLists.txt,
# when every target exists, and stops the configuration with a message
# naming each library that links one above it.

function(seereach_set_layer target layer)
  if(NOT layer IN_LIST SEEREACH_LAYERS)
    message(FATAL_ERROR "seereach_set_layer(${target} ${layer}): unknown level; levels: ${SEEREACH_LAYERS}")
  endif()
  set_property(TARGET ${target} PROPERTY SEEREACH_LAYER ${layer})
endfunction()

# All targets defined in `dir` and its subdirectories.
function(_seereach_targets_below dir out)
  get_property(targets DIRECTORY "${dir}" PROPERTY BUILDSYSTEM_TARGETS)
  get_property(subdirs DIRECTORY "${dir}" PROPERTY SUBDIRECTORIES)
  foreach(sub IN LISTS subdirs)
    _seereach_targets_below("${sub}" sub_targets)
    list(APPEND targets ${sub_targets})
  endforeach()
  set(${out} ${targets} PARENT_SCOPE)
endfunction()

# The level of `target` in `out` ("" when it has none: not a seereach
# library, or one that the rule does not check).
function(_seereach_layer_of target out)
  set(${out} "" PARENT_SCOPE)
  if(NOT TARGET ${target})
    return()
  endif()
  get_target_property(imported ${target} IMPORTED)
  get_target_property(type ${target} TYPE)
  if(imported OR NOT type MATCHES "^(STATIC|SHARED|MODULE|OBJECT|INTERFACE)_LIBRARY$")
    return()
  endif()
  get_target_property(layer ${target} SEEREACH_LAYER)
  if(layer)
    set(${out} ${layer} PARENT_SCOPE)
    return()
  endif()
  get_target_property(source_dir ${target} SOURCE_DIR)
  file(RELATIVE_PATH relative "${PROJECT_SOURCE_DIR}" "${source_dir}")
  string(REGEX REPLACE "/.*" "" folder "${relative}")
  if(folder MATCHES "^(tests|bench|fuzz)$")
    return()
  endif()
  if(NOT folder IN_LIST SEEREACH_LAYERS)
    message(FATAL_ERROR "seereach layering: library ${target} (in ${relative}/) has no level; give it one with "
                        "seereach_set_layer(${target} LEVEL), LEVEL one of: ${SEEREACH_LAYERS}")
  endif()
  set(${out} ${folder} PARENT_SCOPE)
endfunction()

function(seereach_check_layering)
  _seereach_targets_below("${PROJECT_SOURCE_DIR}" targets)
  set(violations "")
  foreach(target IN LISTS targets)
    _seereach_layer_of(${target} layer)
    if(layer STREQUAL "")
      continue()
    endif()
    list(FIND SEEREACH_LAYERS ${layer} level)
    get_target_property(type ${target} TYPE)
    set(links "")
    if(NOT type STREQUAL "INTERFACE_LIBRARY")
      get_target_property(direct ${target} LINK_LIBRARIES)
      if(direct)
        list(APPEND links ${direct})
      endif()
    endif()
    get_target_property(interface ${target} INTERFACE_LINK_LIBRARIES)
    if(interface)
      list(APPEND links ${interface})
    endif()
    foreach(item IN LISTS links)
      # PRIVATE links of a static library appear as $<LINK_ONLY:x>.
      string(REGEX REPLACE "^\\$<LINK_ONLY:(.*)>$" "\\1" item "${item}")
      _seereach_layer_of("${item}" item_layer)
      if(item_layer STREQUAL "")
        continue()
      endif()
      list(FIND SEEREACH_LAYERS ${item_layer} item_level)
      if(item_level GREATER level)
        list(APPEND violations "${target} (${layer}) links ${item} (${item_layer})")
      endif()
    endforeach()
  endforeach()
  if(violations)
    list(REMOVE_DUPLICATES violations)
    list(JOIN violations "\n  " text)
    list(JOIN SEEREACH_LAYERS " < " order)
    message(FATAL_ERROR "seereach layering: a library may link only libraries at or below its level "
                        "(${order}; docs/design.md §5):\n  ${text}")
  endif()
endfunction()
