// SPDX-License-Identifier: BSD-3-Clause
//
// libFuzzer: arbitrary bytes down lodestoned's session input path, as a connection's bytes
// take it — LinkIn (framing, Envelope decoding, sequence rules), then by body: vio, mag and
// range into a SessionCore (its estimator, clock alignment and pose rule), content edits into a
// ContentBook, every pose encoded as the daemon sends it and recorded as a recording frame,
// and the recording read back. Invariants beyond "no crash, no over-read, no UB":
//   - delivered seqs increase strictly; LinkStats add up: frames_ok = delivered + malformed +
//     duplicate + out of order + unnumbered;
//   - every pose encodes, answers the input it says it answers, and is finite or initializing;
//   - every accepted anchor has a version >= 1 that grew by exactly one;
//   - the recording reads back with as many inputs as were fed, none damaged.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "ls_frame.h"
#include "ls_msg.h"
#include "session/content_book.hpp"
#include "session/link.hpp"
#include "session/recording.hpp"
#include "session/session_core.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t *data, std::size_t size);

using namespace lodestone;
using namespace lodestone::session;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t *data, std::size_t size)
{
	if (size < 1) {
		return 0;
	}
	const std::size_t chunk = static_cast<std::size_t>(data[0]) + 1;
	data++;
	size--;
	static const std::vector<BeaconPos> beacons = {
		{0, 0, 0, 2.5}, {1, 12, 0, 2.5}, {2, 12, 8, 2.5}, {3, 0, 8, 2.5}};
	EstimatorConfig cfg;
	cfg.particles = 64;
	LinkIn link;
	SessionCore core(cfg, beacons, nullptr, SessionOptions{});
	ContentBook book(64);
	std::vector<std::uint8_t> rec;
	std::uint64_t delivered = 0, unnumbered = 0, inputs = 0;
	std::uint32_t last = 0;
	std::size_t off = 0;
	while (off < size) {
		const std::size_t n = size - off < chunk ? size - off : chunk;
		(void)link.feed(data + off, n, [&](LinkIn::Verdict v, const ls_envelope &env) {
			if (v == LinkIn::unnumbered) {
				unnumbered++;
			}
			if (v != LinkIn::deliver) {
				return true;
			}
			delivered++;
			if (env.seq != 0) {
				if (env.seq <= last) {
					std::abort();
				}
				last = env.seq;
			}
			switch (env.which_body) {
			case lodestone_v1_Envelope_vio_tag:
			case lodestone_v1_Envelope_mag_tag:
			case lodestone_v1_Envelope_range_tag: {
				inputs++;
				if (!append_frame(rec, env)) {
					std::abort(); // a decoded input must re-encode
				}
				lodestone_v1_PoseEstimate out{};
				if (core.feed(env, out) != reason_none) {
					if (out.input_seq != env.seq) {
						std::abort();
					}
					ls_envelope pe{};
					pe.which_body = lodestone_v1_Envelope_pose_tag;
					pe.body.pose = out;
					std::uint8_t buf[LS_FRAME_MAX_LEN];
					std::size_t len = 0;
					if (ls_msg_frame(&pe, buf, sizeof(buf), &len) != 0) {
						std::abort();
					}
					const PoseOutput p = core.pose();
					if (p.status != PoseStatus::initializing &&
					    !(std::isfinite(p.x) && std::isfinite(p.y) &&
					      std::isfinite(p.theta))) {
						std::abort();
					}
				}
				break;
			}
			case lodestone_v1_Envelope_content_tag: {
				const auto *before = book.find(env.body.content.id);
				const std::uint32_t v0 = before ? before->version : 0;
				const auto r = book.edit(env.body.content, "fuzz", Role::phone,
							 env.seq, "server-id");
				if (r.code == ContentBook::accepted &&
				    (r.state.version < 1 || r.state.version != v0 + 1)) {
					std::abort();
				}
				break;
			}
			default:
				break;
			}
			return true;
		});
		off += n;
	}
	const auto st = link.stats();
	if (st.frames_ok != delivered + st.frames_malformed + st.messages_duplicate +
				    st.messages_out_of_order + unnumbered) {
		std::abort();
	}
	const RecordingInfo info =
		read_recording(rec.data(), rec.size(), [](const ls_envelope &) {});
	if (info.inputs != inputs || info.bad_frames != 0) {
		std::abort();
	}
	return 0;
}
