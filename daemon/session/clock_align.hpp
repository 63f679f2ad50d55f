// SPDX-License-Identifier: BSD-3-Clause
//
// ClockAlign: puts a tag's range timestamps on the phone's clock.
//
// A RangeReport carries the tag's own clock; VIO and magnetometer samples carry the phone's.
// Nothing pairs the two directly, but the stream does: the phone relays each range as it gets
// it, so when a range arrives, the newest phone timestamp the daemon has seen (p_prev) is at
// most the relay latency ℓ after the range's true phone time p. With the tag clock
// tag = p + offset,
//     d = tag − p_prev = offset + (p − p_prev) >= offset − ℓ,
// with near-equality for a range that arrives just after a phone sample. The estimate is the
// minimum of d over a sliding window (as NTP's minimum-delay filter), and
//     p̂ = tag − min d − ℓ.
// The window (by count) follows the 20-ppm drift of two crystals; a jump of d by more than
// `reset_us` either way (tag rebooted, phone clock stepped) starts a new window.
//
// Every p̂ lies between the phone sample that preceded the range in the stream and the range's
// tag time mapped with the window's best offset, so the estimator sees ranges in stream order
// with times consistent with it. When tag and phone share one clock (recorded traces), p̂ falls
// within [p_prev, tag].
//
// Pure: no clock of its own; all times are arguments. Allocation only at construction.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace lodestone::session
{

class ClockAlign
{
      public:
	/**
	 * @param relay_latency_us ℓ: known tag -> phone relay latency (BLE, HID) [µs]
	 * @param window           ranges the minimum is taken over. Precondition: >= 1
	 * @param reset_us         |d − min d| beyond this starts a new window [µs]
	 */
	explicit ClockAlign(std::int64_t relay_latency_us = 0, std::size_t window = 256,
			    std::int64_t reset_us = 10'000'000);

	/// A timestamp on the phone's clock (VIO, magnetometer) arrived.
	void on_phone_time(std::uint64_t phone_us) noexcept;

	/**
	 * Map a range's tag time to the phone's clock.
	 * @return false when no phone time has arrived yet (the range cannot be placed)
	 */
	bool to_phone(std::uint64_t tag_us, std::int64_t &phone_us) noexcept;

	/// Current estimate of tag − phone [µs] (valid after a successful to_phone()).
	std::int64_t offset_us() const noexcept
	{
		return best_ + latency_;
	}
	std::uint64_t resets() const noexcept
	{
		return resets_;
	}

      private:
	struct Sample {
		std::uint64_t n;
		std::int64_t d;
	};
	void push(std::int64_t d) noexcept;

	std::int64_t latency_, reset_;
	std::size_t window_;
	bool have_phone_ = false;
	std::uint64_t phone_us_ = 0;
	// Monotonic deque of (index, d) with increasing d: the front is the window's minimum.
	std::vector<Sample> ring_;
	std::size_t head_ = 0, size_ = 0;
	std::uint64_t n_ = 0;
	std::int64_t best_ = 0;
	std::uint64_t resets_ = 0;
};

} // namespace lodestone::session
