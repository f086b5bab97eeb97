# Writes the code version into version.cpp at build time (run by the omla_version target on every build).
# configure_file leaves the file untouched when the text is the same, so only a new commit or a change to
# the working tree recompiles version.cpp and relinks what uses it.
# Inputs: -DSOURCE_DIR=<checkout> -DINPUT=<version.cpp.in> -DOUTPUT=<version.cpp> -DPROJECT_VERSION=<x.y.z>
execute_process(COMMAND git describe --always --dirty --abbrev=12
                WORKING_DIRECTORY ${SOURCE_DIR}
                OUTPUT_VARIABLE OMLA_GIT_VERSION OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT OMLA_GIT_VERSION)
  set(OMLA_GIT_VERSION "unknown")
endif()
configure_file(${INPUT} ${OUTPUT} @ONLY)
