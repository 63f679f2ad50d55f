// SPDX-License-Identifier: BSD-3-Clause
#include "session/link.hpp"

#include <cstring>

namespace lodestone::session
{

LinkIn::LinkIn()
{
	ls_frame_decoder_init(&dec_);
	std::memset(&env_, 0, sizeof(env_));
}

LinkIn::Verdict LinkIn::classify(const ls_frame &f) noexcept
{
	if (ls_msg_decode(f.payload, f.len, &env_) != 0) {
		malformed_++;
		return malformed;
	}
	const std::uint32_t s = env_.seq;
	if (s == 0) {
		if (env_.which_body == lodestone_v1_Envelope_hello_tag ||
		    env_.which_body == lodestone_v1_Envelope_error_tag) {
			return deliver;
		}
		unsupported_++;
		return unnumbered;
	}
	if (s > last_) {
		// seqs start at 1, so a first seq above 1 means the first ones were lost
		const std::uint32_t gap = s - last_;
		lost_ += gap - 1;
		seen_ = gap >= 64 ? 1 : ((seen_ << gap) | 1);
		last_ = s;
		return deliver;
	}
	const std::uint32_t back = last_ - s;
	if (back < 64 && (seen_ >> back) & 1u) {
		duplicate_++;
		return duplicate;
	}
	out_of_order_++;
	return out_of_order;
}

lodestone_v1_LinkStats LinkIn::stats() const noexcept
{
	lodestone_v1_LinkStats s{};
	const ls_frame_stats &d = dec_.stats;
	s.frames_ok = d.frames_ok;
	s.frames_bad_crc = d.bad_header + d.bad_payload;
	s.frames_oversize = d.oversize;
	s.frames_version = d.bad_version;
	s.frames_malformed = malformed_;
	s.bytes_skipped = d.bytes_skipped;
	s.messages_duplicate = duplicate_;
	s.messages_out_of_order = out_of_order_;
	s.messages_dropped_queue = dropped_queue_;
	s.messages_dropped_rate = dropped_rate_;
	s.messages_lost = lost_;
	s.frames_truncated = d.truncated;
	s.messages_unsupported = unsupported_;
	return s;
}

void add_link_stats(lodestone_v1_LinkStats &a, const lodestone_v1_LinkStats &b) noexcept
{
	a.frames_ok += b.frames_ok;
	a.frames_bad_crc += b.frames_bad_crc;
	a.frames_oversize += b.frames_oversize;
	a.frames_version += b.frames_version;
	a.frames_malformed += b.frames_malformed;
	a.bytes_skipped += b.bytes_skipped;
	a.messages_duplicate += b.messages_duplicate;
	a.messages_out_of_order += b.messages_out_of_order;
	a.messages_dropped_queue += b.messages_dropped_queue;
	a.messages_dropped_rate += b.messages_dropped_rate;
	a.messages_lost += b.messages_lost;
	a.frames_truncated += b.frames_truncated;
	a.messages_unsupported += b.messages_unsupported;
}

} // namespace lodestone::session
