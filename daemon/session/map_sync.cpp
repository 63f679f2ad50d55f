// SPDX-License-Identifier: BSD-3-Clause
#include "session/map_sync.hpp"

#include <cmath>
#include <cstring>
#include <memory>

#include "lodestone.pb.h"
#include "pb_decode.h"
#include "pb_encode.h"

namespace lodestone::session
{

namespace
{

template <std::size_t N> bool copy_string(char (&dst)[N], const std::string &src)
{
	if (src.size() + 1 > N) {
		return false;
	}
	std::memcpy(dst, src.c_str(), src.size() + 1);
	return true;
}

} // namespace

bool encode_contribution(const SegmentState &st, std::vector<std::uint8_t> &out)
{
	// ~36 KB with every cell: on the heap, not the caller's stack
	auto m = std::make_unique<lodestone_v1_MapContribution>();
	*m = lodestone_v1_MapContribution_init_zero;
	constexpr std::size_t cap = sizeof(m->cells) / sizeof(m->cells[0]);
	if (st.cells.size() > cap || !copy_string(m->gateway, st.gateway) ||
	    !copy_string(m->device, st.device)) {
		return false;
	}
	m->segment = st.segment;
	m->session = st.session;
	m->state = static_cast<std::uint32_t>(st.state);
	m->revision = st.revision;
	m->weight = st.weight;
	m->cells_count = static_cast<pb_size_t>(st.cells.size());
	for (std::size_t i = 0; i < st.cells.size(); i++) {
		const auto &[k, c] = st.cells[i];
		auto &o = m->cells[i];
		o.ix = key_ix(k);
		o.iy = key_iy(k);
		o.n = c.n;
		o.c = c.c;
		o.s = c.s;
		o.mag = c.mag;
		o.mag2 = c.mag2;
		o.inc = c.inc;
		o.inc2 = c.inc2;
		for (int j = 0; j < 8; j++) {
			o.sector[j] = c.sector[j];
		}
	}
	std::size_t need = 0;
	if (!pb_get_encoded_size(&need, lodestone_v1_MapContribution_fields, m.get())) {
		return false;
	}
	out.resize(need);
	pb_ostream_t os = pb_ostream_from_buffer(out.data(), out.size());
	if (!pb_encode(&os, lodestone_v1_MapContribution_fields, m.get())) {
		return false;
	}
	out.resize(os.bytes_written);
	return true;
}

bool decode_contribution(const std::uint8_t *p, std::size_t n, SegmentState &st)
{
	auto m = std::make_unique<lodestone_v1_MapContribution>();
	*m = lodestone_v1_MapContribution_init_zero;
	pb_istream_t is = pb_istream_from_buffer(p, n);
	if (!pb_decode(&is, lodestone_v1_MapContribution_fields, m.get()) || m->state > 2) {
		return false;
	}
	st = SegmentState{};
	st.gateway = m->gateway;
	st.segment = m->segment;
	st.session = m->session;
	st.device = m->device;
	st.state = static_cast<int>(m->state);
	st.revision = m->revision;
	st.weight = m->weight;
	st.cells.reserve(m->cells_count);
	for (pb_size_t i = 0; i < m->cells_count; i++) {
		const auto &o = m->cells[i];
		CellSums c;
		c.n = o.n;
		c.c = o.c;
		c.s = o.s;
		c.mag = o.mag;
		c.mag2 = o.mag2;
		c.inc = o.inc;
		c.inc2 = o.inc2;
		for (int j = 0; j < 8; j++) {
			c.sector[j] = o.sector[j];
		}
		st.cells.emplace_back(cell_key(o.ix, o.iy), c);
	}
	return true;
}

bool encode_calibrations(const CalibrationState &st, std::vector<std::uint8_t> &out)
{
	lodestone_v1_DeviceCalibrations m = lodestone_v1_DeviceCalibrations_init_zero;
	constexpr std::size_t cap = sizeof(m.slots) / sizeof(m.slots[0]);
	if (st.slots.size() > cap || !copy_string(m.gateway, st.gateway) ||
	    !copy_string(m.device, st.device)) {
		return false;
	}
	m.revision = st.revision;
	m.slots_count = static_cast<pb_size_t>(st.slots.size());
	for (std::size_t i = 0; i < st.slots.size(); i++) {
		const auto &c = st.slots[i];
		for (int k = 0; k < 3; k++) {
			if (!(std::fabs(c.platform_bias[k]) < 1e30) ||
			    !(std::fabs(c.hard_iron[k]) < 1e30)) {
				return false; // not a float32
			}
		}
		auto &o = m.slots[i];
		o.has_platform_bias_ut = o.has_hard_iron_ut = true;
		o.platform_bias_ut = {static_cast<float>(c.platform_bias[0]),
				      static_cast<float>(c.platform_bias[1]),
				      static_cast<float>(c.platform_bias[2])};
		o.hard_iron_ut = {static_cast<float>(c.hard_iron[0]),
				  static_cast<float>(c.hard_iron[1]),
				  static_cast<float>(c.hard_iron[2])};
		o.observations = c.observations;
		o.since_us = c.since_us;
	}
	std::size_t need = 0;
	if (!pb_get_encoded_size(&need, lodestone_v1_DeviceCalibrations_fields, &m)) {
		return false;
	}
	out.resize(need);
	pb_ostream_t os = pb_ostream_from_buffer(out.data(), out.size());
	if (!pb_encode(&os, lodestone_v1_DeviceCalibrations_fields, &m)) {
		return false;
	}
	out.resize(os.bytes_written);
	return true;
}

bool decode_calibrations(const std::uint8_t *p, std::size_t n, CalibrationState &st)
{
	lodestone_v1_DeviceCalibrations m = lodestone_v1_DeviceCalibrations_init_zero;
	pb_istream_t is = pb_istream_from_buffer(p, n);
	if (!pb_decode(&is, lodestone_v1_DeviceCalibrations_fields, &m) || m.gateway[0] == 0 ||
	    m.device[0] == 0) {
		return false;
	}
	st = CalibrationState{};
	st.gateway = m.gateway;
	st.device = m.device;
	st.revision = m.revision;
	for (pb_size_t i = 0; i < m.slots_count; i++) {
		const auto &o = m.slots[i];
		DeviceCalibration c;
		c.device = st.device;
		const float v[6] = {o.platform_bias_ut.x, o.platform_bias_ut.y,
				    o.platform_bias_ut.z, o.hard_iron_ut.x,
				    o.hard_iron_ut.y,     o.hard_iron_ut.z};
		for (int k = 0; k < 6; k++) {
			if (!std::isfinite(v[k])) {
				return false;
			}
		}
		if (!o.has_platform_bias_ut || !o.has_hard_iron_ut ||
		    !std::isfinite(o.observations) || !(o.observations > 0)) {
			return false;
		}
		for (int k = 0; k < 3; k++) {
			c.platform_bias[k] = v[k];
			c.hard_iron[k] = v[3 + k];
		}
		c.observations = o.observations;
		c.since_us = o.since_us;
		st.slots.push_back(c);
	}
	return true;
}

} // namespace lodestone::session
