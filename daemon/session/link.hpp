// SPDX-License-Identifier: BSD-3-Clause
//
// LinkIn: the receive side of one framed byte stream (TCP, USB bulk, a recording file):
// frame decoding with resynchronization (proto/c/ls_frame.h), Envelope decoding, and the
// sequence-number rules of proto/PROTOCOL.md, with every rejection counted in LinkStats.
//
// Invariants (tested in test/unit/daemon/session/test_link.cpp, fuzzed by
// test/fuzz/fuzz_session_input.cpp):
//   - no input crashes it or makes it read outside its buffers; memory is fixed (no
//     allocation after construction);
//   - every byte fed is accounted: it ends in a delivered frame, a rejected frame or
//     bytes_skipped;
//   - an envelope is delivered at most once per seq and seqs delivered are increasing; seq 0
//     only for hello and error;
//   - frames_ok = delivered + malformed + seq-rejected + unsupported envelopes.
//
// Pure: no I/O, no clock.
#pragma once

#include <cstddef>
#include <cstdint>

#include "ls_frame.h"
#include "ls_msg.h"

namespace lodestone::session
{

class LinkIn
{
      public:
	enum Verdict {
		deliver,      ///< good envelope, new seq
		malformed,    ///< good CRC, not an Envelope
		duplicate,    ///< seq seen before
		out_of_order, ///< seq older than the newest, not seen
		unnumbered,   ///< seq 0 on a body that must be numbered
		bad_version,  ///< frame of another protocol version (the peer should be told)
	};

	LinkIn();

	/**
	 * Feed bytes. For each complete frame, @p handler(Verdict, const ls_envelope &) is called;
	 * the envelope is valid only for Verdict::deliver. A handler returning false stops the
	 * feed (the rest of the input is not consumed: the connection is closing).
	 * @return bytes consumed
	 */
	template <class H> std::size_t feed(const std::uint8_t *in, std::size_t len, H &&handler)
	{
		// never hand the decoder a null pointer (it would offset it, which is UB even by 0)
		static const std::uint8_t none = 0;
		if (!in) {
			in = &none;
			len = 0;
		}
		std::size_t done = 0;
		for (;;) {
			std::size_t used = 0;
			ls_frame f{};
			const int ev =
				ls_frame_decoder_feed(&dec_, in + done, len - done, &used, &f);
			done += used;
			if (ev == LS_FRAME_NEED_MORE) {
				break;
			}
			if (ev == LS_FRAME_OK) {
				const Verdict v = classify(f);
				if (!handler(v, env_)) {
					break;
				}
			} else if (ev == LS_FRAME_BAD_VERSION) {
				if (!handler(bad_version, env_)) {
					break;
				}
			}
		}
		return done;
	}

	/// Counters (frame classes from the decoder, message classes from here).
	lodestone_v1_LinkStats stats() const noexcept;
	/// Version byte of the last bad_version frame.
	std::uint8_t last_version() const noexcept
	{
		return dec_.last_version;
	}

	// Drops decided above this layer, counted in the same LinkStats.
	void count_dropped_queue(std::uint64_t n = 1) noexcept
	{
		dropped_queue_ += n;
	}
	void count_dropped_rate() noexcept
	{
		dropped_rate_++;
	}
	void count_unsupported() noexcept
	{
		unsupported_++;
	}
	/// Highest seq delivered so far (0 before the first).
	std::uint32_t last_seq() const noexcept
	{
		return last_;
	}

      private:
	Verdict classify(const ls_frame &f) noexcept;

	ls_frame_decoder dec_;
	ls_envelope env_;
	std::uint32_t last_ = 0;
	std::uint64_t seen_ = 0; ///< bit k: seq last_ - k delivered
	std::uint64_t malformed_ = 0, duplicate_ = 0, out_of_order_ = 0, lost_ = 0,
		      unsupported_ = 0, dropped_queue_ = 0, dropped_rate_ = 0;
};

/// Add @p b's counters into @p a.
void add_link_stats(lodestone_v1_LinkStats &a, const lodestone_v1_LinkStats &b) noexcept;

} // namespace lodestone::session
