// SPDX-License-Identifier: BSD-3-Clause
#include "session/clock_align.hpp"

#include "core/ensure.hpp"

namespace lodestone::session
{

ClockAlign::ClockAlign(std::int64_t relay_latency_us, std::size_t window, std::int64_t reset_us)
    : latency_(relay_latency_us), reset_(reset_us), window_(window), ring_(window)
{
	LS_ENSURE(window >= 1, "a clock window holds at least one range");
}

void ClockAlign::on_phone_time(std::uint64_t phone_us) noexcept
{
	if (!have_phone_ || phone_us > phone_us_) {
		phone_us_ = phone_us;
	}
	have_phone_ = true;
}

void ClockAlign::push(std::int64_t d) noexcept
{
	const std::size_t cap = ring_.size();
	// drop samples that left the window (front) and samples not smaller than d (back)
	while (size_ > 0 && ring_[head_].n + window_ <= n_) {
		head_ = (head_ + 1) % cap;
		size_--;
	}
	while (size_ > 0 && ring_[(head_ + size_ - 1) % cap].d >= d) {
		size_--;
	}
	ring_[(head_ + size_) % cap] = {n_, d};
	size_++;
	n_++;
	best_ = ring_[head_].d;
}

bool ClockAlign::to_phone(std::uint64_t tag_us, std::int64_t &phone_us) noexcept
{
	if (!have_phone_) {
		return false;
	}
	const std::int64_t d = static_cast<std::int64_t>(tag_us - phone_us_);
	if (size_ > 0 && (d < best_ - reset_ || d > best_ + reset_)) {
		size_ = 0; // a new clock relation: forget the old window
		resets_++;
	}
	push(d);
	phone_us = static_cast<std::int64_t>(tag_us) - best_ - latency_;
	return true;
}

} // namespace lodestone::session
