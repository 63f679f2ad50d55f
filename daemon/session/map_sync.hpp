// SPDX-License-Identifier: BSD-3-Clause
//
// The map between gateways: a crowd-map segment's state (SegmentState, session/crowd_map.hpp)
// as the MapContribution message of lodestone.proto, the payload of the MQTT topic
// `PREFIX/sync/map/GATEWAY/SEGMENT` (daemon/README.md, "MQTT"). Pure: no I/O.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "session/crowd_map.hpp"

namespace lodestone::session
{

/// Protobuf bytes of @p st (false: a string too long or more cells than the message holds).
bool encode_contribution(const SegmentState &st, std::vector<std::uint8_t> &out);
/// @p st from protobuf bytes (false: not a MapContribution within its static sizes).
bool decode_contribution(const std::uint8_t *p, std::size_t n, SegmentState &st);

} // namespace lodestone::session
