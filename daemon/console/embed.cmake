# SPDX-License-Identifier: BSD-3-Clause
# cmake -DIN=console.html -DOUT=console_page.cpp -P embed.cmake: the page as a C++ string.
file(READ ${IN} _page)
string(FIND "${_page}" ")LSPAGE\"" _clash)
if(NOT _clash EQUAL -1)
  message(FATAL_ERROR "${IN} holds the raw string's delimiter )LSPAGE\"")
endif()
file(WRITE ${OUT}.tmp "// generated from console.html by embed.cmake\n#include \"console/console.hpp\"\nconst char *const lodestone::console::kConsolePage = R\"LSPAGE(${_page})LSPAGE\";\n")
file(RENAME ${OUT}.tmp ${OUT})
