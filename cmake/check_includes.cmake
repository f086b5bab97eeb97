# cmake -DSTAGE_DIR=<folder> -DFORBIDDEN="<prefix>;<prefix>..." -P check_includes.cmake
# Fails, naming the file, line and include, when a source or header of the folder includes a header whose
# path starts with one of the prefixes ("train/", "sim/recorder.h"): what keeps a stage's arrows as
# docs/architecture.md draws them.
file(GLOB sources ${STAGE_DIR}/*.cpp ${STAGE_DIR}/*.h)
set(bad "")
foreach(source ${sources})
  file(STRINGS ${source} lines REGEX "^[ \t]*#[ \t]*include[ \t]*[\"<]")
  foreach(line ${lines})
    string(REGEX REPLACE "^[ \t]*#[ \t]*include[ \t]*[\"<]([^\">]*)[\">].*$" "\\1" header "${line}")
    foreach(prefix ${FORBIDDEN})
      string(FIND "${header}" "${prefix}" at)
      if(at EQUAL 0)
        string(APPEND bad "\n  ${source}: #include \"${header}\"")
      endif()
    endforeach()
  endforeach()
endforeach()
if(bad)
  message(FATAL_ERROR "${STAGE_DIR} includes headers of stages it must not depend on (${FORBIDDEN}):${bad}")
endif()
list(LENGTH sources n)
message(STATUS "${STAGE_DIR}: ${n} files, none includes ${FORBIDDEN}")
