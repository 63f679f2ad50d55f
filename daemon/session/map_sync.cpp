// SPDX-License-Identifier: BSD-3-Clause
#include "session/map_sync.hpp"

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

} // namespace lodestone::session
