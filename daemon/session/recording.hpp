// SPDX-License-Identifier: BSD-3-Clause
//
// Session recordings: everything a session received, as a stream of frames (proto/PROTOCOL.md
// framing) that `lodestone replay --format lodestone` plays back through the same SessionCore
// the daemon runs:
//   hello         the session's device (device_id only, never a token), so a replay applies
//                 the device calibrations the session did (recordings before it have none)
//   welcome       session id and the map version the session starts from; again later when
//                 the session switched to a newer map
//   beacon_info   the beacon map the session was created with, one frame per beacon
//   vio/mag/range each input in the order the session processed it, with its Envelope.seq;
//                 Envelope.sent_us holds the gateway's arrival time [µs, CLOCK_REALTIME]
// lodestoned stores recordings in its SQLite store (`store.record = 1`); `lodestone recording
// export` writes one to a .lsr file, which is exactly this stream.
//
// Pure.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/estimator.hpp"
#include "ls_msg.h"

namespace lodestone::session
{

/// Append one envelope as a frame to @p out. @return false if it cannot be encoded.
bool append_frame(std::vector<std::uint8_t> &out, const ls_envelope &env);

struct RecordingInfo {
	std::string session_id;
	std::string device; ///< the session's device ("ID" or "ID:N"; empty: not recorded)
	std::uint32_t map_version = 0;
	std::vector<BeaconPos> beacons;
	std::uint64_t frames = 0, inputs = 0, bad_frames = 0;
};

/**
 * Walk a recording. @p on_env gets every input envelope (vio, mag, range) in order and every
 * later welcome (a map switch); beacons and the first welcome are collected into the info.
 * Damaged frames are skipped and counted (bad_frames).
 */
RecordingInfo read_recording(const std::uint8_t *data, std::size_t len,
			     const std::function<void(const ls_envelope &)> &on_env);

} // namespace lodestone::session
