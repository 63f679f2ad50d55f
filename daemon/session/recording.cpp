// SPDX-License-Identifier: BSD-3-Clause
#include "session/recording.hpp"

#include "ls_frame.h"

namespace lodestone::session
{

bool append_frame(std::vector<std::uint8_t> &out, const ls_envelope &env)
{
	std::uint8_t buf[LS_FRAME_MAX_LEN];
	std::size_t n = 0;
	if (ls_msg_frame(&env, buf, sizeof(buf), &n) != 0) {
		return false;
	}
	out.insert(out.end(), buf, buf + n);
	return true;
}

RecordingInfo read_recording(const std::uint8_t *data, std::size_t len,
			     const std::function<void(const ls_envelope &)> &on_env)
{
	RecordingInfo info;
	static const std::uint8_t none = 0;
	if (!data) {
		data = &none; // the decoder must never offset a null pointer
		len = 0;
	}
	ls_frame_decoder dec;
	ls_frame_decoder_init(&dec);
	ls_envelope env;
	bool inputs_started = false, have_welcome = false;
	std::size_t off = 0;
	for (;;) {
		std::size_t used = 0;
		ls_frame f{};
		const int ev = ls_frame_decoder_feed(&dec, data + off, len - off, &used, &f);
		off += used;
		if (ev == LS_FRAME_NEED_MORE) {
			break;
		}
		if (ev != LS_FRAME_OK) {
			info.bad_frames++;
			continue;
		}
		if (ls_msg_decode(f.payload, f.len, &env) != 0) {
			info.bad_frames++;
			continue;
		}
		info.frames++;
		switch (env.which_body) {
		case lodestone_v1_Envelope_hello_tag:
			if (!inputs_started && info.device.empty()) {
				info.device = env.body.hello.device_id;
			}
			break;
		case lodestone_v1_Envelope_welcome_tag:
			if (!have_welcome) {
				info.session_id = env.body.welcome.session_id;
				info.map_version = env.body.welcome.map_version;
				have_welcome = true;
			} else {
				on_env(env);
			}
			break;
		case lodestone_v1_Envelope_beacon_info_tag:
			if (!inputs_started) {
				const auto &b = env.body.beacon_info;
				info.beacons.push_back(
					{b.id, b.position.x, b.position.y, b.position.z});
			}
			break;
		case lodestone_v1_Envelope_vio_tag:
		case lodestone_v1_Envelope_mag_tag:
		case lodestone_v1_Envelope_range_tag:
			inputs_started = true;
			info.inputs++;
			on_env(env);
			break;
		default:
			info.bad_frames++;
			break;
		}
	}
	return info;
}

} // namespace lodestone::session
