// SPDX-License-Identifier: BSD-3-Clause
#include "stream.hpp"

#include <algorithm>

namespace lodestone::world
{

PhoneStream::PhoneStream(const PhoneSession &session, const std::vector<RangeSample> &ranges,
			 double t0, double t1, double relay_s, double tag_epoch_s, double tag_ppm)
    : s_(session), r_(ranges), t1_(t1), relay_(relay_s), tag_epoch_(tag_epoch_s), tag_ppm_(tag_ppm)
{
	auto after = [t0](const auto &v) {
		return static_cast<std::size_t>(
			std::lower_bound(v.begin(), v.end(), t0,
					 [](const auto &a, double t) { return a.t < t; }) -
			v.begin());
	};
	v_ = after(s_.vio);
	m_ = after(s_.mag);
	k_ = after(r_);
}

bool PhoneStream::next(PhoneEvent &e)
{
	const double inf = 1e300;
	const double tv = v_ < s_.vio.size() && s_.vio[v_].t <= t1_ ? s_.vio[v_].t : inf;
	const double tm = m_ < s_.mag.size() && s_.mag[m_].t <= t1_ ? s_.mag[m_].t : inf;
	const double tr = k_ < r_.size() && r_[k_].t <= t1_ ? r_[k_].t + relay_ : inf;
	if (tv == inf && tm == inf && tr == inf) {
		return false;
	}
	e = PhoneEvent{};
	if (tm <= tr && tm <= tv) {
		e.kind = PhoneEvent::mag, e.send_t = tm, e.index = m_++;
	} else if (tr <= tv) {
		e.kind = PhoneEvent::range, e.send_t = tr, e.index = k_++;
		const double tag_s = tag_epoch_ + r_[e.index].t * (1 + tag_ppm_ * 1e-6);
		e.tag_time_us = static_cast<std::uint64_t>(tag_s * 1e6);
	} else {
		e.kind = PhoneEvent::vio, e.send_t = tv, e.index = v_++;
	}
	return true;
}

} // namespace lodestone::world
