// SPDX-License-Identifier: BSD-3-Clause
//
// One phone's inputs as the phone app sends them: its AR session's VIO and magnetometer and
// the ranges its tag relays, merged in the order they leave the phone. What the evaluation and
// the demo feed the estimator, and what a phone simulator (`lodestone phone --scenario`) sends
// the daemon. The service branch's first scenario world (daemon/sim/scenario.hpp: beacons(),
// next(), the same scenario names) is meant to become a thin adapter over World + PhoneStream.
#pragma once

#include <cstdint>
#include <vector>

#include "phone.hpp"

namespace lodestone::world
{

struct PhoneEvent {
	enum Kind : std::uint8_t {
		vio = 0,
		mag = 1,
		range = 2
	} kind = vio;
	double send_t = 0;     ///< [s] when the phone sends it (ranges: exchange + relay delay)
	std::size_t index = 0; ///< into the session's vio / mag, or the range vector
	std::uint64_t tag_time_us = 0; ///< ranges: the exchange on the tag's own clock
};

class PhoneStream
{
      public:
	/**
	 * The inputs of @p session and the ranges of @p ranges within [t0, t1]. A range reaches
	 * the phone @p relay_s after its exchange (BLE); the tag's clock starts @p tag_epoch_s
	 * before the world and runs @p tag_ppm fast. Both vectors must outlive the stream.
	 */
	PhoneStream(const PhoneSession &session, const std::vector<RangeSample> &ranges, double t0,
		    double t1, double relay_s = 0, double tag_epoch_s = 0, double tag_ppm = 0);

	/// The next event in send order (ties: magnetometer, range, VIO); false at the end.
	bool next(PhoneEvent &e);

	const PhoneSession &session() const noexcept
	{
		return s_;
	}
	const RangeSample &range(const PhoneEvent &e) const noexcept
	{
		return r_[e.index];
	}

      private:
	const PhoneSession &s_;
	const std::vector<RangeSample> &r_;
	double t1_, relay_, tag_epoch_, tag_ppm_;
	std::size_t v_ = 0, m_ = 0, k_ = 0;
};

} // namespace lodestone::world
