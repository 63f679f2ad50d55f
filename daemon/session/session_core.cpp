// SPDX-License-Identifier: BSD-3-Clause
#include "session/session_core.hpp"

#include "session/wire.hpp"

namespace lodestone::session
{

SessionCore::SessionCore(const EstimatorConfig &cfg, const std::vector<BeaconPos> &beacons,
			 const MagMap *map, const SessionOptions &opt)
    : est_(cfg, beacons, map), opt_(opt), align_(opt.relay_latency_us)
{
}

unsigned SessionCore::feed(const ls_envelope &env, lodestone_v1_PoseEstimate &out) noexcept
{
	const PoseStatus before = est_.status();
	unsigned reason = reason_none;
	switch (env.which_body) {
	case lodestone_v1_Envelope_vio_tag: {
		c_.vio++;
		align_.on_phone_time(env.body.vio.time_us);
		est_.on_vio(vio_from_msg(env.body.vio));
		// the rule of io::replay(): a pose per VIO sample once initialized
		started_ = started_ || est_.status() != PoseStatus::initializing;
		if (started_ && opt_.pose_every_vio) {
			reason |= reason_vio;
		}
		break;
	}
	case lodestone_v1_Envelope_mag_tag:
		c_.mag++;
		align_.on_phone_time(env.body.mag.time_us);
		est_.on_mag(mag_from_msg(env.body.mag));
		break;
	case lodestone_v1_Envelope_range_tag: {
		c_.ranges++;
		std::int64_t p_us = 0;
		if (!align_.to_phone(env.body.range.tag_time_us, p_us)) {
			c_.ranges_unaligned++;
			break;
		}
		const double t = p_us > 0 ? static_cast<double>(p_us) / 1e6 : 0.0;
		est_.on_range(range_from_msg(env.body.range, t));
		if ((started_ || est_.status() != PoseStatus::initializing) &&
		    opt_.pose_after_range) {
			reason |= reason_range;
		}
		break;
	}
	default:
		return reason_none;
	}
	c_.inputs++;
	if (est_.status() != before) {
		c_.status_changes++;
		reason |= reason_status;
	}
	if (reason != reason_none) {
		out = lodestone_v1_PoseEstimate{};
		pose_to_msg(est_.pose(), out);
		out.input_seq = env.seq;
		c_.poses++;
	}
	return reason;
}

} // namespace lodestone::session
