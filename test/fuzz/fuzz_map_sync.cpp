// SPDX-License-Identifier: BSD-3-Clause
//
// libFuzzer: arbitrary bytes as another gateway's MQTT payloads (session/map_sync) — the first
// byte picks MapContribution or DeviceCalibrations. Invariants beyond "no crash, no over-read,
// no UB":
//   - a payload that decodes encodes again, and that decodes to the same state (what a
//     gateway accepts it can pass on);
//   - decoded calibrations have a gateway, a device, finite values and observations > 0;
//   - an accepted segment state goes into a CrowdMap (put_remote) whose map stays finite, and
//     the same state again is stale, never applied twice.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "session/crowd_map.hpp"
#include "session/map_sync.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t *data, std::size_t size);

using namespace lodestone;
using namespace lodestone::session;

namespace
{

// Equal, NaN to NaN (a NaN is carried, and put_remote refuses it).
bool eq(double a, double b)
{
	return a == b || (std::isnan(a) && std::isnan(b));
}

bool same_cells(const SegmentState &a, const SegmentState &b)
{
	if (a.cells.size() != b.cells.size()) {
		return false;
	}
	for (std::size_t i = 0; i < a.cells.size(); i++) {
		const CellSums &x = a.cells[i].second, &y = b.cells[i].second;
		if (a.cells[i].first != b.cells[i].first || !eq(x.n, y.n) || !eq(x.c, y.c) ||
		    !eq(x.s, y.s) || !eq(x.mag, y.mag) || !eq(x.inc, y.inc)) {
			return false;
		}
	}
	return true;
}

void segment(const std::uint8_t *p, std::size_t n)
{
	SegmentState st;
	if (!decode_contribution(p, n, st)) {
		return;
	}
	std::vector<std::uint8_t> again;
	if (!encode_contribution(st, again)) {
		std::abort();
	}
	SegmentState back;
	if (!decode_contribution(again.data(), again.size(), back) || back.gateway != st.gateway ||
	    back.segment != st.segment || back.session != st.session || back.device != st.device ||
	    back.state != st.state || back.revision != st.revision || !eq(back.weight, st.weight) ||
	    !same_cells(st, back)) {
		std::abort();
	}
	CrowdMap m;
	const auto v = m.put_remote(st, 1.0, 1000);
	if (v == CrowdMap::remote_applied) {
		if (!std::isfinite(m.total_weight())) {
			std::abort();
		}
		for (const auto &e : m.snapshot().entries()) {
			if (!std::isfinite(e.cell.n) || !std::isfinite(e.cell.c) ||
			    !std::isfinite(e.cell.s)) {
				std::abort();
			}
		}
		if (m.put_remote(st, 1.0, 2000) == CrowdMap::remote_applied) {
			std::abort(); // the same revision twice
		}
	}
}

void calibrations(const std::uint8_t *p, std::size_t n)
{
	CalibrationState st;
	if (!decode_calibrations(p, n, st)) {
		return;
	}
	if (st.gateway.empty() || st.device.empty()) {
		std::abort();
	}
	for (const auto &c : st.slots) {
		for (int k = 0; k < 3; k++) {
			if (!std::isfinite(c.hard_iron[k]) || !std::isfinite(c.platform_bias[k])) {
				std::abort();
			}
		}
		if (!(c.observations > 0) || c.device != st.device) {
			std::abort();
		}
	}
	std::vector<std::uint8_t> again;
	CalibrationState back;
	if (!encode_calibrations(st, again) ||
	    !decode_calibrations(again.data(), again.size(), back) || back.gateway != st.gateway ||
	    back.device != st.device || back.revision != st.revision ||
	    back.slots.size() != st.slots.size()) {
		std::abort();
	}
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t *data, std::size_t size)
{
	if (size < 1) {
		return 0;
	}
	if (data[0] & 1) {
		calibrations(data + 1, size - 1);
	} else {
		segment(data + 1, size - 1);
	}
	return 0;
}
