// SPDX-License-Identifier: BSD-3-Clause
#include "session/wire.hpp"

#include <cmath>
#include <cstring>

namespace lodestone::session
{

double us_to_s(std::uint64_t us) noexcept
{
	return static_cast<double>(us) / 1e6;
}

std::uint64_t s_to_us(double s) noexcept
{
	if (!(s > 0) || !std::isfinite(s) || s > 1.8e13) {
		return 0;
	}
	return static_cast<std::uint64_t>(std::llround(s * 1e6));
}

VioInput vio_from_msg(const lodestone_v1_VioPose &m) noexcept
{
	VioInput v{};
	v.t = us_to_s(m.time_us);
	v.px = m.position.x;
	v.py = m.position.y;
	v.pz = m.position.z;
	if (m.has_orientation) {
		v.qw = m.orientation.w;
		v.qx = m.orientation.x;
		v.qy = m.orientation.y;
		v.qz = m.orientation.z;
	} else {
		v.qw = 1;
		v.qx = v.qy = v.qz = 0;
	}
	switch (m.tracking) {
	case lodestone_v1_TrackingState_TRACKING_NORMAL:
		v.tracking = Tracking::normal;
		break;
	case lodestone_v1_TrackingState_TRACKING_LIMITED:
		v.tracking = Tracking::limited;
		break;
	default:
		v.tracking = Tracking::not_available;
		break;
	}
	return v;
}

MagInput mag_from_msg(const lodestone_v1_MagSample &m) noexcept
{
	MagInput g{};
	g.t = us_to_s(m.time_us);
	g.bx = m.field_ut.x;
	g.by = m.field_ut.y;
	g.bz = m.field_ut.z;
	g.calibrated = m.calibrated;
	if (m.has_platform_bias_ut) {
		g.platform_bias[0] = m.platform_bias_ut.x;
		g.platform_bias[1] = m.platform_bias_ut.y;
		g.platform_bias[2] = m.platform_bias_ut.z;
		g.has_platform_bias = true;
	}
	return g;
}

RangeInput range_from_msg(const lodestone_v1_RangeReport &m, double t_s) noexcept
{
	RangeInput r{};
	r.t = t_s;
	r.beacon = m.beacon_id;
	r.range_m = static_cast<double>(m.range_mm) / 1000.0;
	r.nlos = m.has_quality ? static_cast<double>(m.quality.nlos) : -1.0;
	r.seq = m.seq;
	return r;
}

void vio_to_msg(const VioInput &v, lodestone_v1_VioPose &m) noexcept
{
	m.time_us = s_to_us(v.t);
	m.has_position = true;
	m.position.x = static_cast<float>(v.px);
	m.position.y = static_cast<float>(v.py);
	m.position.z = static_cast<float>(v.pz);
	m.has_orientation = true;
	m.orientation.w = static_cast<float>(v.qw);
	m.orientation.x = static_cast<float>(v.qx);
	m.orientation.y = static_cast<float>(v.qy);
	m.orientation.z = static_cast<float>(v.qz);
	switch (v.tracking) {
	case Tracking::normal:
		m.tracking = lodestone_v1_TrackingState_TRACKING_NORMAL;
		break;
	case Tracking::limited:
		m.tracking = lodestone_v1_TrackingState_TRACKING_LIMITED;
		break;
	default:
		m.tracking = lodestone_v1_TrackingState_TRACKING_NOT_AVAILABLE;
		break;
	}
}

void mag_to_msg(const MagInput &g, lodestone_v1_MagSample &m) noexcept
{
	m.time_us = s_to_us(g.t);
	m.has_field_ut = true;
	m.field_ut.x = static_cast<float>(g.bx);
	m.field_ut.y = static_cast<float>(g.by);
	m.field_ut.z = static_cast<float>(g.bz);
	m.calibrated = g.calibrated;
	m.accuracy = g.calibrated ? lodestone_v1_MagAccuracy_MAG_ACCURACY_HIGH
				  : lodestone_v1_MagAccuracy_MAG_ACCURACY_UNRELIABLE;
	m.has_platform_bias_ut = g.has_platform_bias;
	if (g.has_platform_bias) {
		m.platform_bias_ut.x = static_cast<float>(g.platform_bias[0]);
		m.platform_bias_ut.y = static_cast<float>(g.platform_bias[1]);
		m.platform_bias_ut.z = static_cast<float>(g.platform_bias[2]);
	}
}

void range_to_msg(const RangeInput &r, std::uint64_t tag_time_us, std::uint32_t tag_id,
		  lodestone_v1_RangeReport &m) noexcept
{
	m.tag_id = tag_id;
	m.beacon_id = r.beacon;
	m.seq = r.seq;
	double mm = std::round(r.range_m * 1000.0);
	if (!(mm == mm)) {
		mm = 2147483647.0;
	}
	mm = mm > 2147483647.0 ? 2147483647.0 : (mm < -2147483647.0 ? -2147483647.0 : mm);
	m.range_mm = static_cast<std::int32_t>(mm);
	m.tag_time_us = tag_time_us;
	m.has_quality = true;
	m.quality.nlos = static_cast<float>(r.nlos);
}

void pose_to_msg(const PoseOutput &p, lodestone_v1_PoseEstimate &m) noexcept
{
	m.time_us = s_to_us(p.t);
	m.has_translation = true;
	m.translation.x = static_cast<float>(p.tx);
	m.translation.y = static_cast<float>(p.ty);
	m.translation.z = static_cast<float>(p.tz);
	m.theta = static_cast<float>(p.theta);
	m.has_position = true;
	m.position.x = static_cast<float>(p.x);
	m.position.y = static_cast<float>(p.y);
	m.position.z = static_cast<float>(p.z);
	m.sigma_xy = static_cast<float>(p.sigma_xy);
	m.sigma_z = static_cast<float>(p.sigma_z);
	m.sigma_theta = static_cast<float>(p.sigma_theta);
	m.status = static_cast<lodestone_v1_PoseStatus>(static_cast<int>(p.status));
	m.scale = static_cast<float>(p.scale);
	m.range_seq = p.range_seq;
}

PoseOutput pose_from_msg(const lodestone_v1_PoseEstimate &m) noexcept
{
	PoseOutput p;
	p.t = us_to_s(m.time_us);
	p.x = m.position.x;
	p.y = m.position.y;
	p.z = m.position.z;
	p.theta = m.theta;
	p.tx = m.translation.x;
	p.ty = m.translation.y;
	p.tz = m.translation.z;
	p.scale = m.scale;
	p.sigma_xy = m.sigma_xy;
	p.sigma_z = m.sigma_z;
	p.sigma_theta = m.sigma_theta;
	const int st = static_cast<int>(m.status);
	p.status = st >= 0 && st <= 3 ? static_cast<PoseStatus>(st) : PoseStatus::lost;
	p.range_seq = m.range_seq;
	return p;
}

void copy_str(char *dst, std::size_t cap, const char *src) noexcept
{
	if (cap == 0) {
		return;
	}
	std::size_t n = std::strlen(src);
	n = n < cap - 1 ? n : cap - 1;
	std::memcpy(dst, src, n);
	dst[n] = '\0';
}

} // namespace lodestone::session
