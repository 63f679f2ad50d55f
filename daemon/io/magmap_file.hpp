// SPDX-License-Identifier: BSD-3-Clause
//
// The magnetic map's file format, version 1: a text header then one line per cell of the
// finest level, every statistic printed with 17 significant digits so a map reads back exactly.
//
//   lodestone-magmap 1
//   cell_m 0.3
//   levels 4
//   version 1234
//   cells 2
//   ix,iy,n,c,s,mag,mag2,inc,inc2,sectors,sessions
//   -12,40,31,...
//
// Written to a temporary file, flushed and renamed over the target, so a crash leaves either
// the old map or the new one, never half of one.
#pragma once

#include <string>

#include "core/magmap.hpp"

namespace lodestone::io
{

/// @throws InputError naming the file and line of a problem (bad header, version, column)
MagMap read_magmap(const std::string &path);

/// @throws InputError if the file cannot be written
void write_magmap(const MagMap &map, const std::string &path);

} // namespace lodestone::io
