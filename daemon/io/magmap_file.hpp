// SPDX-License-Identifier: BSD-3-Clause
//
// The magnetic map's file format: a text header then one line per cell of the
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
// Version 2 added the device calibrations ("calibrations K", then a column line and K
// "calibration ..." lines when K > 0). Version 3 adds the beacon frame the map was built in
// ("beacons K" and K "beacon id,x,y,z" lines after the calibrations): `lodestone replay --map`
// warns when a trace's beacons are not the map's. A map written without beacons is written as
// version 2, which every earlier reader reads.
//
// Written to a temporary file, flushed and renamed over the target, so a crash leaves either
// the old map or the new one, never half of one.
#pragma once

#include <string>
#include <vector>

#include "core/estimator.hpp"
#include "core/magmap.hpp"

namespace lodestone::io
{

/// @param beacons if not null, receives the map's beacon frame (empty before version 3)
/// @throws InputError naming the file and line of a problem (bad header, version, column)
MagMap read_magmap(const std::string &path, std::vector<BeaconPos> *beacons = nullptr);

/// @param beacons the beacon frame the map was built in (none: a version 2 file)
/// @throws InputError if the file cannot be written
void write_magmap(const MagMap &map, const std::string &path,
		  const std::vector<BeaconPos> &beacons = {});

} // namespace lodestone::io
