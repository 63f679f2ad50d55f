// SPDX-License-Identifier: BSD-3-Clause
//
// The map between gateways: a crowd-map segment's state (SegmentState, session/crowd_map.hpp)
// as the MapContribution message of lodestone.proto, the payload of the MQTT topic
// `PREFIX/sync/map/GATEWAY/SEGMENT`, and one device's calibrations as DeviceCalibrations, the
// payload of `PREFIX/sync/cal/GATEWAY/DEVICE` (daemon/README.md, "MQTT"). Pure: no I/O.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/magmap.hpp"
#include "session/crowd_map.hpp"

namespace lodestone::session
{

/// Protobuf bytes of @p st (false: a string too long or more cells than the message holds).
bool encode_contribution(const SegmentState &st, std::vector<std::uint8_t> &out);
/// @p st from protobuf bytes (false: not a MapContribution within its static sizes).
bool decode_contribution(const std::uint8_t *p, std::size_t n, SegmentState &st);

/// The calibrations one gateway fitted for one device (none: the device has none).
struct CalibrationState {
	std::string gateway, device;
	std::uint64_t revision = 0;           ///< origin's clock [us]
	std::vector<DeviceCalibration> slots; ///< each of @c device
};

/// Protobuf bytes of @p st (false: a string too long, more slots than the message holds, or a
/// value that is not a finite float32).
bool encode_calibrations(const CalibrationState &st, std::vector<std::uint8_t> &out);
/// @p st from protobuf bytes (false: not a DeviceCalibrations within its static sizes, or a
/// value that is not finite, or observations not positive).
bool decode_calibrations(const std::uint8_t *p, std::size_t n, CalibrationState &st);

} // namespace lodestone::session
