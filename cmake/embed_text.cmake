# SPDX-License-Identifier: Apache-2.0
# Writes OUTPUT, a C++ file defining `const char* const sparkle::NAME` as the text of INPUT (a raw
# string literal), so that the binary works from any folder. Run by add_custom_command whenever
# INPUT changes.
file(READ "${INPUT}" text)
set(delim "SPK_TEXT")
string(FIND "${text}" ")${delim}\"" clash)
if(NOT clash EQUAL -1)
  message(FATAL_ERROR "${INPUT} holds the raw string's delimiter )${delim}\"")
endif()
file(WRITE "${OUTPUT}" "// Generated from ${INPUT} by cmake/embed_text.cmake; do not edit.\n"
  "namespace sparkle {\n"
  "extern const char* const ${NAME};\n"
  "const char* const ${NAME} = R\"${delim}(${text})${delim}\";\n"
  "}\n")
