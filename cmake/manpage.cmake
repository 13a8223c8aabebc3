# cmake -DTOOL=<path> -DNAME=<one-line description> -DOUT=<page.1> [-DEMULATOR=<cmd;args>] -P manpage.cmake
# Writes TOOL's manual page with help2man from its --help and --version. A tool with subcommands
# (a "Subcommands:" section in its --help) gets each subcommand's --help as a section of the page.
cmake_minimum_required(VERSION 3.20)
foreach(v TOOL NAME OUT HELP2MAN)
  if(NOT DEFINED ${v})
    message(FATAL_ERROR "manpage.cmake: ${v} is not set")
  endif()
endforeach()
get_filename_component(tool_name "${TOOL}" NAME)

execute_process(COMMAND ${EMULATOR} "${TOOL}" --help OUTPUT_VARIABLE help RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "${tool_name} --help exited with ${rc}")
endif()

# The subcommand names: the indented first words after "Subcommands:" up to the next blank line.
set(subcommands "")
string(FIND "${help}" "\nSubcommands:\n" at)
if(NOT at EQUAL -1)
  string(SUBSTRING "${help}" ${at} -1 tail)
  string(REPLACE "\n" ";" lines "${tail}")
  list(REMOVE_AT lines 0 1)
  foreach(line IN LISTS lines)
    if(line MATCHES "^[ ]+([a-z][a-z0-9-]*)")
      list(APPEND subcommands "${CMAKE_MATCH_1}")
    elseif(line STREQUAL "" OR NOT line MATCHES "^[ ]")
      break()
    endif()
  endforeach()
endif()

# TEXT as a roff no-fill block: backslashes and leading control characters escaped.
function(roff_nofill text out)
  string(REPLACE "\\" "\\e" text "${text}")
  string(REGEX REPLACE "(^|\n)([.'])" "\\1\\\\&\\2" text "${text}")
  set(${out} ".nf\n${text}\n.fi\n" PARENT_SCOPE)
endfunction()

# The "Examples:" block (up to its blank line) becomes the EXAMPLES section as written (help2man
# would refill its lines into one paragraph); the wrapper below removes it from the --help text.
set(include_text "")
string(REGEX MATCH "\nExamples:\n([^\n]+\n)+" examples "${help}")
if(examples)
  string(REGEX REPLACE "^\nExamples:\n" "" examples "${examples}")
  roff_nofill("${examples}" examples)
  string(APPEND include_text "[EXAMPLES]\n${examples}")
endif()

# Each subcommand's --help, no-fill, in a SUBCOMMANDS section.
set(sub_text "")
foreach(sub IN LISTS subcommands)
  execute_process(COMMAND ${EMULATOR} "${TOOL}" ${sub} --help OUTPUT_VARIABLE sub_help RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${tool_name} ${sub} --help exited with ${rc}")
  endif()
  roff_nofill("${sub_help}" sub_help)
  string(APPEND sub_text ".SS \"${tool_name} ${sub}\"\n${sub_help}")
endforeach()
if(sub_text)
  string(APPEND include_text "[SUBCOMMANDS]\n${sub_text}")
endif()

get_filename_component(out_dir "${OUT}" DIRECTORY)
set(include_args "")
if(include_text)
  set(include_file "${out_dir}/${tool_name}.h2m")
  file(WRITE "${include_file}" "${include_text}")
  set(include_args --include "${include_file}")
endif()

# help2man runs the tool through a wrapper that drops the Examples block from --help and puts an
# emulator (cross builds) in front.
set(run "${out_dir}/run/${tool_name}")
list(JOIN EMULATOR " " emulator_line)
file(WRITE "${run}" "#!/bin/sh
if [ \"$1\" = --help ]; then
  ${emulator_line} \"${TOOL}\" --help | sed '/^Examples:$/,/^$/d'
else
  exec ${emulator_line} \"${TOOL}\" \"$@\"
fi
")
file(CHMOD "${run}" PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE)
execute_process(
  COMMAND "${HELP2MAN}" --no-info --section=1 --source=Binocle "--manual=Binocle manual"
          --name=${NAME} ${include_args} --output=${OUT}.tmp "${run}"
  RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "help2man failed on ${tool_name} (${rc})")
endif()
file(RENAME "${OUT}.tmp" "${OUT}")
