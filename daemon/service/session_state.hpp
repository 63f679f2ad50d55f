// SPDX-License-Identifier: BSD-3-Clause
//
// A live session as the I/O thread and its worker share it: the bounded input ring (I/O ->
// worker), the current connection, and the worker-owned filter state. One session per device
// (a token's device, or one of its sub-devices "ID:N"); it outlives connections for
// `session.linger_s` so a phone that reconnects continues where it was.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/estimator.hpp"
#include "core/magmap.hpp"
#include "ls_msg.h"
#include "service/row_thinned.hpp"
#include "service/spsc.hpp"
#include "session/content_book.hpp"
#include "session/crowd_map.hpp"
#include "session/session_core.hpp"

namespace lodestone::service
{

/// One input on its way to the worker (the body of a vio, mag or range envelope).
struct InputSlot {
	pb_size_t kind = 0; ///< lodestone_v1_Envelope_*_tag
	std::uint32_t seq = 0;
	std::uint64_t arrival_us = 0; ///< CLOCK_REALTIME
	union Body {
		lodestone_v1_VioPose vio;
		lodestone_v1_MagSample mag;
		lodestone_v1_RangeReport range;
	} body{};
};

/// What a worker hands back to the I/O thread.
struct OutSlot {
	enum Kind : std::uint8_t {
		k_pose,       ///< send `pose` to the session's connection
		k_resume,     ///< the session's input ring drained: read its connection again
		k_no_beacons, ///< the store has no beacons: tell the device
		k_ended,      ///< the worker finished the session
	} kind = k_pose;
	std::uint64_t session = 0;
	std::uint64_t conn = 0;
	std::uint64_t arrival_us = 0; ///< of the input that produced the pose
	unsigned reason = 0;
	lodestone_v1_PoseEstimate pose{};
};

struct Session {
	Session(std::uint64_t id_, std::string device_, std::string store_device_,
		session::Role role_, double weight_, std::vector<BeaconPos> beacons_,
		std::size_t queue, bool record_)
	    : in(queue), id(id_), device_weight(weight_), name("s" + std::to_string(id_)),
	      device(std::move(device_)), store_device(std::move(store_device_)),
	      beacons(std::move(beacons_)), role(role_), record(record_)
	{
	}

	// (the cache-line-aligned ring first: the least padding)
	SpscRing<InputSlot> in;
	const std::uint64_t id;
	const double device_weight;     ///< map trust when the session started (< 0: new)
	const std::string name;         ///< Welcome.session_id
	const std::string device;       ///< full device id (with ":N" for sub-devices)
	const std::string store_device; ///< the store's device (trust, permissions)
	const std::vector<BeaconPos> beacons;
	class Worker *worker = nullptr;            ///< set once, by the I/O thread
	std::atomic<std::uint64_t> conn{0};        ///< current connection id, 0 if none
	std::atomic<std::uint64_t> out_dropped{0}; ///< poses the worker could not hand over
	std::atomic<int> status{0};                ///< PoseStatus, for stats
	std::atomic<bool> want_resume{false};      ///< the I/O thread paused reading
	std::atomic<bool> ending{false};           ///< finish after the queued inputs
	const session::Role role;
	const bool record;
	/// Capabilities of the newest Hello that took this session (I/O thread only): what the
	/// device sends and wants, so a content-only editor is not shown as a phone without a pose
	std::uint32_t caps = 0;

	// ---- worker-owned
	struct Work {
		std::unique_ptr<session::SessionCore> core;
		std::shared_ptr<const MagMap> map;
		std::uint32_t map_version = 0;
		std::unique_ptr<session::ChunkBuilder> chunk;
		std::uint32_t chunk_seq = 0;
		std::uint64_t chunk_wall_us = 0; ///< when the chunk's first observation came
		PoseStatus last_status = PoseStatus::initializing;
		std::vector<std::uint8_t> rec;
		std::uint32_t rec_chunk = 0;
		std::uint64_t rec_flushed_us = 0;
		bool no_beacons_told = false;
		double t_last = 0; ///< session time of the newest input [s]
		/// the session's map observations (thinned within each chunk's cell, so that every
		/// row it contributed keeps some), for its device calibration and the recalibration
		/// of its contributions (Worker::calibrate); capped at map.calibration_observations
		RowThinned<session::TimedObservation, session::CellKey> cal{1};
	} w;
};

} // namespace lodestone::service
