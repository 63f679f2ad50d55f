// SPDX-License-Identifier: BSD-3-Clause
//
// SessionCore: what lodestoned does with one device's inputs, as a pure function of the input
// stream. It places ranges on the phone's clock (ClockAlign), feeds the estimator in stream
// order, and decides which inputs answer with a PoseEstimate:
//   - every VioPose once the estimator has initialized (the rows `lodestone replay` writes),
//   - every RangeReport once initialized (the pose a range produced: latency accounting),
//   - any input after which the status changed.
// The daemon's workers, `lodestone replay --wire` and `lodestone replay --format lodestone`
// all run this class, so a trace streamed into the daemon and the same trace replayed offline
// give the same poses.
//
// Pure: no I/O, no clock, no threads; noexcept after construction.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/estimator.hpp"
#include "ls_msg.h"
#include "session/clock_align.hpp"

namespace lodestone::session
{

struct SessionOptions {
	bool pose_every_vio = true;        ///< answer every VioPose once initialized
	bool pose_after_range = true;      ///< answer every RangeReport once initialized
	std::int64_t relay_latency_us = 0; ///< ClockAlign ℓ
};

/// Why a pose was produced (bit set).
enum PoseReason : std::uint8_t {
	reason_none = 0,
	reason_vio = 1,
	reason_range = 2,
	reason_status = 4,
};

struct SessionCounters {
	std::uint64_t inputs = 0, vio = 0, mag = 0, ranges = 0;
	std::uint64_t ranges_unaligned = 0; ///< range before any phone time: dropped
	std::uint64_t poses = 0;
	std::uint64_t status_changes = 0;
};

class SessionCore
{
      public:
	/// Precondition: @p beacons not empty (see Estimator). @p map may be null.
	SessionCore(const EstimatorConfig &cfg, const std::vector<BeaconPos> &beacons,
		    const MagMap *map, const SessionOptions &opt);

	/**
	 * Feed one input (Envelope body vio, mag or range; others are ignored and return 0).
	 * @param seq  the input's Envelope.seq, copied into PoseEstimate.input_seq
	 * @param out  filled when a pose is due
	 * @return PoseReason bits; non-zero means *@p out holds the pose to send
	 */
	unsigned feed(const ls_envelope &env, lodestone_v1_PoseEstimate &out) noexcept;

	/// Estimator output at the newest input.
	PoseOutput pose() const noexcept
	{
		return est_.pose();
	}
	PoseStatus status() const noexcept
	{
		return est_.status();
	}
	/// True once the estimator left `initializing` for the first time.
	bool started() const noexcept
	{
		return started_;
	}
	void set_map(const MagMap *map) noexcept
	{
		est_.set_map(map);
	}
	std::vector<MagObservation> take_contributions()
	{
		return est_.take_contributions();
	}
	const EstimatorCounters &estimator_counters() const noexcept
	{
		return est_.counters();
	}
	const Estimator &estimator() const noexcept
	{
		return est_;
	}
	const SessionCounters &counters() const noexcept
	{
		return c_;
	}
	const ClockAlign &clock() const noexcept
	{
		return align_;
	}

      private:
	Estimator est_;
	SessionOptions opt_;
	ClockAlign align_;
	bool started_ = false;
	SessionCounters c_;
};

} // namespace lodestone::session
