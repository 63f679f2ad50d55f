// SPDX-License-Identifier: BSD-3-Clause
//
// CrowdMap: contributions add up, an inconsistent session is rolled back exactly, trust is
// earned and lost, one session cannot dominate a cell, decay ages and prunes, a changed room
// heals, a session recalibrated with its device's hard iron holds what the corrected field would
// have made, and the store's view (deltas) stays the sum of its rows. Two gateways that exchange
// their segments' states (as MapContribution bytes) hold the same map, and a rollback or a
// revocation on one is one on the other.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <vector>

#include "core/fixed.hpp"
#include "session/crowd_map.hpp"
#include "session/map_sync.hpp"
#include "lodestone.pb.h"
#include "pb_encode.h"
#include "cmocka_cpp.hpp"

using namespace lodestone;
using namespace lodestone::session;

namespace
{

constexpr double kPi = 3.14159265358979323846;

// The room's field direction in F_BEAC, and a changed one (furniture moved) beyond x = 6 m.
double field(double x, double y, bool changed = false)
{
	return 0.3 + 0.2 * std::sin(x) * std::cos(0.5 * y) + (changed && x > 6 ? 1.2 : 0.0);
}

// What @p b holds, as the session's next chunk.
void take_chunk(std::vector<MapChunk> &out, ChunkBuilder &b, std::uint64_t session,
		const char *device)
{
	MapChunk c;
	c.session = session;
	c.device = device;
	c.t_start = b.t_start();
	c.seq = static_cast<std::uint32_t>(out.size() + 1);
	c.cells = b.take();
	out.push_back(std::move(c));
}

// A walk along y = 1.5 from x = 0.1 to 7.9: `per_cell` observations in each 30 cm cell, the
// session's view of the field rotated by `bias` (a wrong heading, a bad magnetometer).
std::vector<MapChunk> walk(std::uint64_t session, const char *device, double bias,
			   int per_cell = 10, bool changed = false, double t0 = 0)
{
	std::vector<MapChunk> out;
	double t = t0;
	for (int i = 0; i < 26; i++) {
		const double x = 0.15 + 0.3 * i; // 0.15 .. 7.65
		ChunkBuilder b(0.30);
		for (int k = 0; k < per_cell; k++) {
			MagObservation o;
			o.x = x + 0.01 * k;
			o.y = 1.5;
			o.dir_rad = field(o.x, o.y, changed) + bias + 0.02 * std::sin(7.0 * k);
			o.magnitude_ut = 45;
			o.inclination_rad = 1.1;
			o.device_yaw_rad = 0.8 * k; // several headings
			b.add(o, t);
			t += 0.02;
		}
		take_chunk(out, b, session, device);
	}
	return out;
}

CrowdMap::ChunkVerdict feed(CrowdMap &m, const std::vector<MapChunk> &w)
{
	CrowdMap::ChunkVerdict last = CrowdMap::chunk_applied;
	for (const auto &c : w) {
		const auto v = m.add_chunk(c, 1000);
		if (v == CrowdMap::session_inconsistent) {
			return v;
		}
		last = v;
	}
	return last;
}

std::map<std::pair<int, int>, MagCell> cells_of(const CrowdMap &m)
{
	std::map<std::pair<int, int>, MagCell> out;
	for (const auto &e : m.snapshot().entries()) {
		out[{e.ix, e.iy}] = e.cell;
	}
	return out;
}

// A phone that reads the room's field (horizontal 20 µT along field(), 40 µT down) through a
// hard iron @p b fixed in its own frame, turned a different way at every sample: the
// observations ChunkBuilder gets, with dev, q and θ kept (the estimator's rotation:
// F_BEAC = Rz(θ) R(q) F_DEV), each with the session time of its chunk.
std::vector<TimedObservation> read_through(const double b[3], double t0 = 0, bool turning = true)
{
	std::vector<TimedObservation> out;
	const double zero[3] = {0, 0, 0};
	for (int i = 0; i < 26; i++) {
		const double x = 0.15 + 0.3 * i;
		const double t = t0 + 0.2 * i; // one chunk per cell
		for (int k = 0; k < 12; k++) {
			MagObservation o;
			o.x = x + 0.01 * k;
			o.y = 1.5;
			// attitude: yaw ψ, then a tilt φ about the device x axis
			// (a walker: the heading changes slowly along the walk; or it holds one, and
			// the hard iron turns every direction about the same way)
			const double psi = turning ? 0.12 * k + 0.25 * i
						   : 0.3 + 0.05 * std::sin(1.1 * k),
				     phi = 0.4 * std::sin(1.3 * k);
			const double q_yaw[4] = {std::cos(psi / 2), 0, 0, std::sin(psi / 2)};
			const double q_tilt[4] = {std::cos(phi / 2), std::sin(phi / 2), 0, 0};
			o.q[0] = q_yaw[0] * q_tilt[0];
			o.q[1] = q_yaw[0] * q_tilt[1];
			o.q[2] = q_yaw[3] * q_tilt[1];
			o.q[3] = q_yaw[3] * q_tilt[0];
			o.theta = 0.7;
			// R = Rz(θ) R(q); the phone reads R^T F + b
			const double w = o.q[0], qx = o.q[1], qy = o.q[2], qz = o.q[3];
			const double a[3][3] = {{1 - 2 * (qy * qy + qz * qz),
						 2 * (qx * qy - w * qz), 2 * (qx * qz + w * qy)},
						{2 * (qx * qy + w * qz),
						 1 - 2 * (qx * qx + qz * qz),
						 2 * (qy * qz - w * qx)},
						{2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx),
						 1 - 2 * (qx * qx + qy * qy)}};
			double r[3][3];
			for (int j = 0; j < 3; j++) {
				r[0][j] = std::cos(o.theta) * a[0][j] - std::sin(o.theta) * a[1][j];
				r[1][j] = std::sin(o.theta) * a[0][j] + std::cos(o.theta) * a[1][j];
				r[2][j] = a[2][j];
			}
			const double d = field(o.x, o.y);
			const double f[3] = {20 * std::cos(d), 20 * std::sin(d), -40};
			for (int j = 0; j < 3; j++) {
				o.dev[j] = r[0][j] * f[0] + r[1][j] * f[1] + r[2][j] * f[2] + b[j];
			}
			o.device_yaw_rad = psi + o.theta;
			out.push_back({t, remove_hard_iron(o, zero)}); // dir, |B|, inclination
		}
	}
	return out;
}

std::vector<MapChunk> chunks_of(std::uint64_t session, const char *device,
				const std::vector<TimedObservation> &obs)
{
	std::vector<MapChunk> out;
	ChunkBuilder b(0.30);
	for (std::size_t i = 0; i < obs.size(); i++) {
		if (i > 0 && obs[i].t != obs[i - 1].t) {
			take_chunk(out, b, session, device);
		}
		b.add(obs[i].o, obs[i].t);
	}
	take_chunk(out, b, session, device);
	return out;
}

std::vector<TimedObservation> corrected(std::vector<TimedObservation> obs, const double b[3])
{
	for (auto &x : obs) {
		x.o = remove_hard_iron(x.o, b);
	}
	return obs;
}

void test_converged_sessions_build_a_map_of_the_field(void **)
{
	CrowdMap m;
	assert_int_equal(feed(m, walk(1, "a", 0)), CrowdMap::chunk_applied);
	assert_int_equal(feed(m, walk(2, "b", 0)), CrowdMap::chunk_applied);
	const MagMap s = m.snapshot();
	assert_true(s.cells() >= 25);
	for (int i = 0; i < 10; i++) {
		const double x = 0.5 + 0.7 * i;
		const MagLookup l = s.lookup(x, 1.5);
		assert_true(l.ok);
		assert_true(std::fabs(std::remainder(l.mean_rad - field(x, 1.5), 2 * kPi)) < 0.05);
	}
	// weights: two new devices at 0.5, ten observations each per cell
	assert_true(std::fabs(m.total_weight() - 2 * 0.5 * 10 * 26) < 1e-9);
}

void test_a_chunk_counts_each_observation_by_its_weight(void **)
{
	// An observation counts by its weight, as in MagMap::add: four at full weight pointing
	// east and four at a quarter pointing north make one east-north-east cell of weight 5,
	// every sum by the same weights.
	ChunkBuilder b(0.30);
	for (int i = 0; i < 8; i++) {
		MagObservation o;
		o.x = 1.05, o.y = 2.05;
		o.dir_rad = i < 4 ? 0.0 : kPi / 2;
		o.magnitude_ut = i < 4 ? 40.0 : 50.0;
		o.inclination_rad = 1.0;
		o.device_yaw_rad = 0.1;
		o.weight = i < 4 ? 1.0 : 0.25;
		b.add(o, 0.1 * i);
	}
	const auto cells = b.take();
	assert_int_equal(cells.size(), 1);
	const CellSums &c = cells[0].second;
	assert_true(std::fabs((c.n) - (5.0)) < 1e-12);
	assert_true(std::fabs(std::atan2(c.s, c.c) - std::atan2(1.0, 4.0)) < 1e-9);
	assert_true(std::fabs((c.mag / c.n) - ((4 * 40.0 + 50.0) / 5)) < 1e-9);
	assert_true(std::fabs((c.inc / c.n) - (1.0)) < 1e-12);
	assert_true(std::fabs((c.sector[0]) - (5.0)) < 1e-12);
}

void test_an_inconsistent_session_is_rolled_back_exactly(void **)
{
	CrowdMap m;
	(void)feed(m, walk(1, "a", 0));
	(void)feed(m, walk(2, "b", 0));
	m.session_end(1, 2000);
	m.session_end(2, 2000);
	const auto before = cells_of(m);
	// b was compared with a (a had nobody to compare with while it walked alone)
	assert_true(m.device_weight("b") > 0.5);
	assert_true(m.device_weight("a") == 0.5);
	// a phone whose magnetometer reads the field rotated by 60°
	assert_int_equal(feed(m, walk(3, "bad", 60 * kPi / 180)), CrowdMap::session_inconsistent);
	const auto after = cells_of(m);
	assert_int_equal(after.size(), before.size());
	for (const auto &[k, c] : before) {
		const MagCell &d = after.at(k);
		assert_true(c.n == d.n && c.c == d.c && c.s == d.s && c.mag == d.mag); // bit-exact
	}
	assert_true(m.device_weight("bad") < 0.5 * 0.3);
	// its later chunks are ignored
	assert_int_equal(m.add_chunk(walk(3, "bad", 60 * kPi / 180)[0], 3000),
			 CrowdMap::chunk_ignored);
	assert_int_equal(m.counters().sessions_inconsistent, 1);
}

void test_one_session_adds_at_most_its_cap_to_a_cell(void **)
{
	CrowdMapParams p;
	p.session_cell_cap = 8;
	CrowdMap m(p);
	// standing still: 200 observations in one cell
	ChunkBuilder b(0.3);
	for (int k = 0; k < 200; k++) {
		MagObservation o;
		o.x = 1.0;
		o.y = 1.0;
		o.dir_rad = 0.5;
		o.device_yaw_rad = 0.1 * k;
		b.add(o, 0.01 * k);
	}
	MapChunk c;
	c.session = 1;
	c.device = "still";
	c.cells = b.take();
	(void)m.add_chunk(c, 1);
	(void)m.add_chunk(c, 2);
	assert_true(std::fabs(m.total_weight() - 8.0) < 1e-12);
	assert_true(m.counters().capped >= 2);
}

void test_a_collapsed_session_loses_its_recent_segments(void **)
{
	CrowdMapParams p;
	p.segment_s = 1.0;
	p.lost_rollback_segments = 2;
	CrowdMap m(p);
	const auto w = walk(1, "a", 0, 10);
	(void)feed(m, w); // 26 chunks of 0.2 s: 6 segments
	const double full = m.total_weight();
	m.session_lost(1, 5000);
	const double left = m.total_weight();
	assert_true(left < full && left > 0.4 * full);
	assert_int_equal(m.counters().segments_rolled_back, 2);
}

void test_a_recalibrated_session_is_the_one_that_read_the_corrected_field(void **)
{
	const double b[3] = {2.0, -1.5, 1.0}; // µT, about 7° of a 20 µT horizontal field
	const auto raw = read_through(b);
	CrowdMapParams p;
	p.segment_s = 1.0; // 6 segments
	CrowdMap m(p), truth(p);
	(void)feed(m, chunks_of(1, "a", raw));
	(void)feed(truth, chunks_of(1, "a", corrected(raw, b)));
	// the hard iron turns each sample's direction by a different angle: the cells are off
	double off = 0;
	for (const auto &[k, c] : cells_of(m)) {
		const double x = (k.first + 0.5) * 0.3;
		off = std::max(off, std::fabs(std::remainder(std::atan2(c.s, c.c) - field(x, 1.5),
							     2 * kPi)));
	}
	assert_true(off > 2 * kPi / 180);
	(void)m.take_delta();
	SegmentState s0;
	assert_true(m.export_segment(1, s0));
	const Recalibration r = m.recalibrate_session(1, corrected(raw, b), 9000);
	assert_int_equal(r.rows, 26);
	assert_int_equal(r.rows_held, 26);
	assert_int_equal(r.observations, raw.size());
	assert_true(r.mean_change_rad > 1 * kPi / 180 && r.mean_change_rad < off);
	assert_int_equal(m.counters().rows_recalibrated, 26);
	// the map is now the one the corrected field would have made, to rounding
	const auto got = cells_of(m), want = cells_of(truth);
	assert_int_equal(got.size(), want.size());
	for (const auto &[k, c] : want) {
		const MagCell &d = got.at(k);
		assert_true(c.n == d.n);
		assert_true(std::fabs(c.c - d.c) < 1e-9 && std::fabs(c.s - d.s) < 1e-9);
		assert_true(std::fabs(c.mag - d.mag) < 1e-9 && std::fabs(c.inc - d.inc) < 1e-9);
	}
	// the store and the other gateways hear it: rows rewritten, segment states newer
	const MapDelta d = m.take_delta();
	assert_int_equal(d.rows.size(), 26);
	SegmentState s1;
	assert_true(m.export_segment(1, s1));
	assert_true(s1.revision > s0.revision);
	// again with the same observations: nothing moves
	const Recalibration again = m.recalibrate_session(1, corrected(raw, b), 9100);
	assert_true(again.mean_change_rad < 1e-9);
}

void test_a_recalibrated_session_is_judged_again(void **)
{
	// A phone held at one heading: its hard iron turns every direction it reads by about the
	// same angle, a bias that keeps its session from counting as consistent (> 10°) though it
	// is not rejected (< 25°).
	const double b[3] = {3.5, 4.5, 1.0}; // µT: across the 20 µT horizontal field
	const auto raw = read_through(b, 0, false);
	const auto made = [&] {
		CrowdMap m;
		(void)feed(m, walk(1, "a", 0));
		(void)feed(m, walk(2, "b", 0));
		m.session_end(1, 2000);
		m.session_end(2, 2000);
		assert_int_equal(feed(m, chunks_of(3, "hard", raw)), CrowdMap::chunk_applied);
		return m;
	};
	CrowdMap plain = made(), m = made();
	double bias = 0, n = 0;
	assert_true(m.session_bias(3, bias, n));
	assert_true(std::fabs(bias) > 10 * kPi / 180 && std::fabs(bias) < 25 * kPi / 180);
	const double w = m.device_weight("hard");
	const auto c0 = plain.counters().sessions_consistent; // session 2 (1 had no reference)
	assert_int_equal(c0, 1);
	// as it read the field: it ends without earning trust
	plain.session_end(3, 3000);
	assert_true(plain.device_weight("hard") == w);
	assert_int_equal(plain.counters().sessions_consistent, c0);
	// recalibrated with its hard iron: judged again from its rows, consistent, and it earns
	// its device's reward when it ends
	const Recalibration r = m.recalibrate_session(3, corrected(raw, b), 2500);
	assert_int_equal(r.rows, 26);
	assert_true(r.rejudged);
	assert_true(std::fabs(r.bias_before_rad - bias) < 1e-12);
	assert_false(r.consistent_before);
	assert_true(r.consistent_after);
	assert_true(std::fabs(r.bias_after_rad) < 1 * kPi / 180); // the field as it is
	assert_true(r.disagree_after == 0);
	double after = 0;
	assert_true(m.session_bias(3, after, n));
	assert_true(after == r.bias_after_rad);
	m.session_end(3, 3000);
	assert_true(std::fabs(m.device_weight("hard") - (w + CrowdMapParams{}.reward)) < 1e-12);
	assert_int_equal(m.counters().sessions_consistent, c0 + 1);
	// and the other way: recalibrated with a wrong offset, a consistent session earns nothing
	const double none[3] = {0, 0, 0}, wrong[3] = {-3.5, -4.5, -1.0};
	CrowdMap m2;
	(void)feed(m2, walk(1, "a", 0));
	(void)feed(m2, walk(2, "b", 0));
	const auto good = read_through(none, 0, false);
	(void)feed(m2, chunks_of(3, "fine", good));
	const double w2 = m2.device_weight("fine");
	const Recalibration r2 = m2.recalibrate_session(3, corrected(good, wrong), 2500);
	assert_true(r2.rejudged && r2.consistent_before && !r2.consistent_after);
	m2.session_end(3, 3000);
	assert_true(m2.device_weight("fine") == w2);
}

void test_recalibration_leaves_rolled_back_and_ended_sessions_alone(void **)
{
	const double b[3] = {2.0, -1.5, 1.0};
	const auto raw = read_through(b);
	CrowdMapParams p;
	p.segment_s = 1.0;
	p.lost_rollback_segments = 2;
	CrowdMap m(p);
	(void)feed(m, chunks_of(1, "a", raw));
	m.session_lost(1, 5000); // the last two segments (6 cells) leave the map
	const auto left = cells_of(m);
	const double w = m.total_weight();
	const Recalibration r = m.recalibrate_session(1, corrected(raw, b), 6000);
	assert_int_equal(r.rows, left.size()); // the live segments' rows only
	assert_int_equal(r.rows_held, left.size());
	assert_true(std::fabs(m.total_weight() - w) < 1e-9 * w); // weights stay as applied
	const auto after = cells_of(m);
	assert_int_equal(after.size(), left.size());
	for (const auto &[k, c] : left) {
		assert_true(after.count(k) == 1 && after.at(k).n == c.n);
	}
	// a thinned list: rows it has nothing for keep what they had
	std::vector<TimedObservation> few(raw.begin(), raw.begin() + 12); // the first cell
	const auto before = cells_of(m);
	const Recalibration r1 = m.recalibrate_session(1, few, 6500);
	assert_int_equal(r1.rows, 1);
	assert_int_equal(r1.rows_held, left.size()); // the rest keep what they had, and it says so
	const auto now = cells_of(m);
	for (const auto &[k, c] : before) {
		assert_true(k.first == 0 || (now.at(k).c == c.c && now.at(k).s == c.s));
	}
	// an ended or unknown session has nothing to recalibrate
	m.session_end(1, 7000);
	assert_int_equal(m.recalibrate_session(1, corrected(raw, b), 8000).rows, 0);
	assert_int_equal(m.recalibrate_session(99, corrected(raw, b), 8000).rows, 0);
	// nor has a rejected one
	CrowdMap m2;
	(void)feed(m2, walk(1, "a", 0));
	(void)feed(m2, walk(2, "b", 0));
	assert_int_equal(feed(m2, walk(3, "bad", 60 * kPi / 180)), CrowdMap::session_inconsistent);
	const double w2 = m2.total_weight();
	assert_int_equal(m2.recalibrate_session(3, corrected(raw, b), 9000).rows, 0);
	assert_true(m2.total_weight() == w2);
}

void test_decay_ages_the_map_and_prunes_what_is_left(void **)
{
	CrowdMap m;
	(void)feed(m, walk(1, "a", 0));
	const double w0 = m.total_weight();
	m.decay(0.5);
	assert_true(std::fabs(m.total_weight() - 0.5 * w0) < 1e-9 * w0);
	const auto d = m.take_delta();
	assert_true(d.decay == 0.5);
	assert_true(d.cells.size() >= 26); // cells are rewritten after a decay
	for (int k = 0; k < 20; k++) {
		m.decay(0.5);
	}
	assert_int_equal(m.cells(), 0); // everything below prune_n
}

void test_a_rearranged_room_heals(void **)
{
	CrowdMap m;
	for (std::uint64_t s = 1; s <= 4; s++) {
		(void)feed(m, walk(s, "old", 0, 10, false, 0));
	}
	const double x = 7.05;
	const double old_dir = m.snapshot().lookup(x, 1.5).mean_rad;
	assert_true(std::fabs(std::remainder(old_dir - field(x, 1.5, false), 2 * kPi)) < 0.05);
	// the furniture moved: beyond x = 6 m the field turned by 1.2 rad. Sessions see it
	// there, and agree with the map everywhere else (most of their walk).
	for (std::uint64_t s = 10; s < 16; s++) {
		assert_int_equal(feed(m, walk(s, "new", 0, 10, true, 0)), CrowdMap::chunk_applied);
	}
	const double now = m.snapshot().lookup(x, 1.5).mean_rad;
	assert_true(std::fabs(std::remainder(now - field(x, 1.5, true), 2 * kPi)) < 0.15);
	assert_true(m.counters().cells_healed > 0);
	// cells where nothing changed keep their direction
	const double same = m.snapshot().lookup(2.0, 1.5).mean_rad;
	assert_true(std::fabs(std::remainder(same - field(2.0, 1.5), 2 * kPi)) < 0.05);
}

void test_revoking_a_device_takes_all_of_it_out(void **)
{
	CrowdMap m;
	(void)feed(m, walk(1, "keep", 0));
	const auto before = cells_of(m);
	(void)feed(m, walk(2, "gone", 0));
	(void)feed(m, walk(3, "gone", 0));
	m.revoke_device("gone", 10);
	const auto after = cells_of(m);
	assert_int_equal(after.size(), before.size());
	for (const auto &[k, c] : before) {
		assert_true(after.at(k).n == c.n && after.at(k).c == c.c);
	}
}

void test_tombstones_are_listed_by_the_time_of_their_rollback(void **)
{
	CrowdMap m;
	(void)feed(m, walk(1, "keep", 0));
	(void)feed(m, walk(2, "gone", 0));
	m.revoke_device("gone", 100000); // chunks went in at t = 1000 us
	(void)feed(m, walk(3, "late", 0));
	m.revoke_device("late", 500000);
	std::vector<std::uint64_t> gone, late;
	for (std::uint64_t id : m.own_segments()) {
		SegmentState st;
		assert_true(m.export_segment(id, st));
		if (st.device == "gone") {
			gone.push_back(id);
		} else if (st.device == "late") {
			late.push_back(id);
		}
	}
	assert_false(gone.empty());
	assert_false(late.empty());
	// live segments never; a tombstone once its rollback is older than the cutoff
	assert_true(m.own_tombstones_before(100000).empty());
	assert_true(m.own_tombstones_before(100001) == gone);
	assert_true(m.own_tombstones_before(500000) == gone);
	std::vector<std::uint64_t> both = gone;
	both.insert(both.end(), late.begin(), late.end());
	std::sort(both.begin(), both.end());
	assert_true(m.own_tombstones_before(~std::uint64_t{0}) == both);
	// another gateway's tombstones are its to retract, not ours
	CrowdMap b;
	SegmentState st;
	assert_true(m.export_segment(gone.front(), st));
	st.gateway = "gw-other";
	assert_int_equal(b.put_remote(st, 1.0, 600000), CrowdMap::remote_applied);
	assert_true(b.own_tombstones_before(~std::uint64_t{0}).empty());
}

void test_the_stores_rows_sum_to_its_cells_and_load_back(void **)
{
	// Apply every delta to a model of the two tables, as Store::apply_map_delta does.
	CrowdMap m;
	std::map<std::pair<std::uint64_t, CellKey>, CellSums> rows;
	std::map<CellKey, CellSums> cells;
	std::map<std::uint64_t, MapDelta::Segment> segs;
	auto apply = [&](const MapDelta &d) {
		if (d.decay != 1.0) {
			for (auto it = rows.begin(); it != rows.end();) {
				it->second.scale(d.decay);
				it = it->second.n < d.prune_n ? rows.erase(it) : std::next(it);
			}
		}
		for (const auto &g : d.segments) {
			segs[g.id] = g;
		}
		for (const auto &r : d.rows) {
			if (r.erase) {
				rows.erase({r.segment, r.key});
			} else {
				rows[{r.segment, r.key}] = r.sums;
			}
		}
		for (const auto &c : d.cells) {
			if (c.erase) {
				cells.erase(c.key);
			} else {
				cells[c.key] = c.sums;
			}
		}
	};
	(void)feed(m, walk(1, "a", 0));
	apply(m.take_delta());
	(void)feed(m, walk(2, "b", 0));
	(void)feed(m, walk(3, "bad", 1.0));
	apply(m.take_delta());
	m.decay(0.9);
	(void)feed(m, walk(4, "c", 0, 5));
	apply(m.take_delta());
	m.session_lost(4, 99);
	apply(m.take_delta());
	std::map<CellKey, CellSums> sum;
	for (const auto &[k, r] : rows) {
		assert_true(segs.at(k.first).state != 2);
		sum[k.second].add(r);
	}
	assert_int_equal(sum.size(), cells.size());
	for (const auto &[k, c] : cells) {
		assert_true(std::fabs(sum[k].n - c.n) <= 1e-9 * c.n);
		assert_true(std::fabs(sum[k].c - c.c) <= 1e-9 * std::fabs(c.n));
	}
	// a new CrowdMap loaded from the rows is the same map
	CrowdMap back;
	for (const auto &[id, g] : segs) {
		back.load_segment(id, g.session, g.device, g.state, g.last_chunk, g.created_us);
	}
	for (const auto &[k, r] : rows) {
		back.load_row(k.first, k.second, r);
	}
	const auto a = cells_of(m), b = cells_of(back);
	assert_int_equal(a.size(), b.size());
	for (const auto &[k, c] : a) {
		assert_true(std::fabs(b.at(k).n - c.n) <= 1e-9 * c.n);
	}
}

// Every own segment of @p from that changed (all: ids empty) to @p to, through the wire bytes.
int send_states(const CrowdMap &from, const char *gateway, CrowdMap &to, std::uint64_t now)
{
	int applied = 0;
	for (std::uint64_t id : from.own_segments()) {
		SegmentState st;
		assert_true(from.export_segment(id, st));
		st.gateway = gateway;
		std::vector<std::uint8_t> bytes;
		assert_true(encode_contribution(st, bytes));
		SegmentState back;
		assert_true(decode_contribution(bytes.data(), bytes.size(), back));
		applied += to.put_remote(back, 1.0, now) == CrowdMap::remote_applied;
	}
	return applied;
}

void assert_same_map(const CrowdMap &a, const CrowdMap &b)
{
	const auto ca = cells_of(a), cb = cells_of(b);
	assert_int_equal(ca.size(), cb.size());
	for (const auto &[k, c] : ca) {
		const MagCell &d = cb.at(k);
		assert_true(std::fabs(c.n - d.n) <= 1e-12 * c.n);
		assert_true(std::fabs(c.c - d.c) <= 1e-12 * c.n);
		assert_true(std::fabs(c.s - d.s) <= 1e-12 * c.n);
		assert_true(std::fabs(c.mag - d.mag) <= 1e-12 * c.mag);
		assert_int_equal(c.sessions, d.sessions);
		assert_int_equal(c.sectors, d.sectors);
	}
}

void test_two_gateways_exchanging_states_hold_the_same_map(void **)
{
	CrowdMap a, b;
	(void)feed(a, walk(1, "pa", 0));
	(void)feed(b, walk(1, "pb", 0)); // the same session id on the other gateway
	assert_true(send_states(a, "A", b, 5000) > 0);
	assert_true(send_states(b, "B", a, 5000) > 0);
	assert_same_map(a, b);
	// two sessions in every cell: the other gateway's is a session of its own here
	for (const auto &[k, c] : cells_of(a)) {
		assert_int_equal(c.sessions, 2);
	}
	// the same states again, or each other's echoes, change nothing
	assert_int_equal(send_states(a, "A", b, 6000), 0);
	assert_int_equal(send_states(b, "B", a, 6000), 0);
	assert_true(b.counters().remote_stale > 0);
	assert_same_map(a, b);
	// nobody's weight was applied twice, and remote devices get no weight here
	assert_true(std::fabs(b.total_weight() - 2 * 0.5 * 10 * 26) < 1e-9);
	assert_true(b.device_weight("pa") == 0.5);
}

void test_a_rollback_and_a_revocation_on_one_gateway_roll_back_on_the_other(void **)
{
	CrowdMap a, b;
	(void)feed(a, walk(1, "good", 0));
	(void)feed(a, walk(2, "good2", 0));
	(void)send_states(a, "A", b, 2000);
	const auto two = cells_of(b);
	// a bad phone on A: compared with A's map, rolled back there; B follows
	// (B gets every state as it goes, so it had the bad rows before A judged them)
	bool judged = false, had_bad = false;
	std::uint64_t t = 3000;
	for (const auto &c : walk(3, "bad", 1.0)) {
		judged = judged || a.add_chunk(c, t) == CrowdMap::session_inconsistent;
		(void)send_states(a, "A", b, t++);
		had_bad = had_bad || b.total_weight() > 2 * 0.5 * 10 * 26 + 1;
	}
	assert_true(judged && had_bad);
	assert_same_map(a, b);
	const auto now = cells_of(b);
	assert_int_equal(now.size(), two.size());
	for (const auto &[k, c] : two) {
		assert_true(std::fabs(now.at(k).n - c.n) <= 1e-12 * c.n);
	}
	// revoking a device on A takes it out of B's map too
	a.revoke_device("good2", 4000);
	(void)send_states(a, "A", b, 5000);
	assert_same_map(a, b);
	assert_true(std::fabs(b.total_weight() - 0.5 * 10 * 26) < 1e-9);
	// revoking a device of the same name on B leaves A's rows alone: A judges its own
	b.revoke_device("good", 6000);
	assert_same_map(a, b);
}

void test_states_out_of_order_and_malformed_ones_change_nothing(void **)
{
	CrowdMap a, b;
	const auto w = walk(1, "pa", 0);
	std::vector<SegmentState> states;
	for (const auto &c : w) {
		(void)a.add_chunk(c, 1000 + c.seq); // a new revision of the open segment each time
		SegmentState st;
		assert_true(a.export_segment(a.own_segments().back(), st));
		st.gateway = "A";
		states.push_back(st);
	}
	// the newest first, then all the older ones: the newest stays
	for (auto it = states.rbegin(); it != states.rend(); ++it) {
		(void)b.put_remote(*it, 1.0, 9000);
	}
	for (const auto &st : states) {
		(void)b.put_remote(st, 1.0, 9000);
	}
	(void)send_states(a, "A", b, 9000);
	assert_same_map(a, b);
	SegmentState bad = states.back();
	bad.revision += 1000;
	bad.cells.front().second.n = std::nan("");
	assert_int_equal(b.put_remote(bad, 1.0, 9100), CrowdMap::remote_rejected);
	bad = states.back();
	bad.revision += 1000;
	bad.gateway.clear();
	assert_int_equal(b.put_remote(bad, 1.0, 9100), CrowdMap::remote_rejected);
	bad = states.back();
	bad.revision += 1000;
	bad.state = 2; // a tombstone with cells
	assert_int_equal(b.put_remote(bad, 1.0, 9100), CrowdMap::remote_rejected);
	assert_same_map(a, b);
	const std::uint8_t junk[] = {0xff, 0xff, 0xff};
	SegmentState j;
	assert_false(decode_contribution(junk, sizeof(junk), j));
}

void test_device_calibrations_cross_as_a_message_and_bad_ones_are_refused(void **)
{
	CalibrationState st;
	st.gateway = "gw1";
	st.device = "phone-a:2";
	st.revision = 1234567;
	DeviceCalibration c;
	c.platform_bias[0] = 31, c.platform_bias[1] = -18, c.platform_bias[2] = 24.5;
	c.hard_iron[0] = 2.0, c.hard_iron[1] = -1.5, c.hard_iron[2] = 0.25;
	c.observations = 4321;
	c.since_us = 1766500000123456; // a gateway clock [us]: exact in uint64
	st.slots = {c, c};
	st.slots[1].hard_iron[0] = -3;
	st.slots[1].since_us = 0; // not known
	std::vector<std::uint8_t> bytes;
	assert_true(encode_calibrations(st, bytes));
	CalibrationState back;
	assert_true(decode_calibrations(bytes.data(), bytes.size(), back));
	assert_string_equal(back.gateway.c_str(), "gw1");
	assert_string_equal(back.device.c_str(), "phone-a:2");
	assert_int_equal(back.revision, 1234567);
	assert_int_equal(back.slots.size(), 2);
	for (int k = 0; k < 3; k++) { // these values are exact in float32
		assert_true(back.slots[0].platform_bias[k] == c.platform_bias[k]);
		assert_true(back.slots[0].hard_iron[k] == c.hard_iron[k]);
	}
	assert_true(back.slots[1].hard_iron[0] == -3 && back.slots[1].observations == 4321);
	assert_true(back.slots[0].since_us == c.since_us && back.slots[1].since_us == 0);
	// none: a device that has no calibration (revoked) is a message too
	st.slots.clear();
	assert_true(encode_calibrations(st, bytes));
	assert_true(decode_calibrations(bytes.data(), bytes.size(), back));
	assert_true(back.slots.empty());
	// more slots than a message holds, a device id too long: not encoded
	st.slots.assign(5, c);
	assert_false(encode_calibrations(st, bytes));
	st.slots = {c};
	st.device = std::string(65, 'x');
	assert_false(encode_calibrations(st, bytes));
	st.device = "p";
	// refused on the way in: no origin, not finite, a fit from no observations, junk
	auto refused = [&](const CalibrationState &bad) {
		std::vector<std::uint8_t> b;
		assert_true(encode_calibrations(bad, b));
		CalibrationState x;
		return !decode_calibrations(b.data(), b.size(), x);
	};
	CalibrationState bad = st;
	bad.gateway.clear();
	assert_true(refused(bad));
	bad = st;
	bad.slots[0].hard_iron[1] = std::nan("");
	assert_false(encode_calibrations(bad, bytes));
	bad.slots[0].hard_iron[1] = 1e300; // infinite as float32
	assert_false(encode_calibrations(bad, bytes));
	// ... and a message that carries one anyway is refused
	lodestone_v1_DeviceCalibrations m = lodestone_v1_DeviceCalibrations_init_zero;
	std::strcpy(m.gateway, "gw9");
	std::strcpy(m.device, "p");
	m.slots_count = 1;
	m.slots[0].has_platform_bias_ut = m.slots[0].has_hard_iron_ut = true;
	m.slots[0].hard_iron_ut.y = HUGE_VALF;
	m.slots[0].observations = 10;
	std::uint8_t raw[256];
	pb_ostream_t os = pb_ostream_from_buffer(raw, sizeof(raw));
	assert_true(pb_encode(&os, lodestone_v1_DeviceCalibrations_fields, &m));
	assert_false(decode_calibrations(raw, os.bytes_written, back));
	m.slots[0].hard_iron_ut.y = 0;
	os = pb_ostream_from_buffer(raw, sizeof(raw));
	assert_true(pb_encode(&os, lodestone_v1_DeviceCalibrations_fields, &m));
	assert_true(decode_calibrations(raw, os.bytes_written, back));
	bad = st;
	bad.slots[0].observations = 0;
	assert_true(refused(bad));
	assert_false(refused(st));
	const std::uint8_t junk[] = {0xff, 0xff, 0xff};
	assert_false(decode_calibrations(junk, sizeof(junk), back));
}

void test_a_segment_holds_at_most_one_message_of_cells(void **)
{
	CrowdMapParams p;
	p.segment_max_cells = 4;
	CrowdMap m(p);
	(void)feed(m, walk(1, "a", 0)); // 26 cells in one segment_s
	std::size_t most = 0;
	for (std::uint64_t id : m.own_segments()) {
		SegmentState st;
		assert_true(m.export_segment(id, st));
		most = std::max(most, st.cells.size());
	}
	assert_int_equal(most, 4);
	assert_true(m.own_segments().size() >= 7);
	MapChunk big = walk(2, "b", 0).front();
	for (int i = 0; i < 5; i++) {
		big.cells.emplace_back(cell_key(100 + i, 100), big.cells.front().second);
	}
	assert_int_equal(m.add_chunk(big, 2000), CrowdMap::chunk_ignored);
}

void test_remote_segments_load_back_from_the_store(void **)
{
	CrowdMap a, b;
	(void)feed(a, walk(1, "pa", 0));
	(void)send_states(a, "A", b, 2000);
	// the store's view of B: its segments (remote ones with their origin) and rows
	const MapDelta d = b.take_delta();
	CrowdMap back;
	for (const auto &g : d.segments) {
		back.load_segment(g.id, g.session, g.device, g.state, g.last_chunk, g.created_us,
				  g.updated_us);
		assert_false(g.origin.empty());
		back.load_remote(g.id, g.origin, g.origin_segment, g.origin_session, g.revision,
				 g.state);
	}
	for (const auto &r : d.rows) {
		if (!r.erase) {
			back.load_row(r.segment, r.key, r.sums);
		}
	}
	assert_same_map(b, back);
	// the states that come again after a restart (retained) are not newer
	assert_int_equal(send_states(a, "A", back, 3000), 0);
	assert_same_map(b, back);
	// a newer one is
	a.revoke_device("pa", 4000);
	assert_true(send_states(a, "A", back, 5000) > 0);
	assert_int_equal(back.cells(), 0);
}

} // namespace

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_converged_sessions_build_a_map_of_the_field),
		cmocka_unit_test(test_tombstones_are_listed_by_the_time_of_their_rollback),
		cmocka_unit_test(test_a_chunk_counts_each_observation_by_its_weight),
		cmocka_unit_test(test_an_inconsistent_session_is_rolled_back_exactly),
		cmocka_unit_test(test_one_session_adds_at_most_its_cap_to_a_cell),
		cmocka_unit_test(test_a_collapsed_session_loses_its_recent_segments),
		cmocka_unit_test(
			test_a_recalibrated_session_is_the_one_that_read_the_corrected_field),
		cmocka_unit_test(test_a_recalibrated_session_is_judged_again),
		cmocka_unit_test(test_recalibration_leaves_rolled_back_and_ended_sessions_alone),
		cmocka_unit_test(test_decay_ages_the_map_and_prunes_what_is_left),
		cmocka_unit_test(test_a_rearranged_room_heals),
		cmocka_unit_test(test_revoking_a_device_takes_all_of_it_out),
		cmocka_unit_test(test_the_stores_rows_sum_to_its_cells_and_load_back),
		cmocka_unit_test(test_two_gateways_exchanging_states_hold_the_same_map),
		cmocka_unit_test(
			test_a_rollback_and_a_revocation_on_one_gateway_roll_back_on_the_other),
		cmocka_unit_test(test_states_out_of_order_and_malformed_ones_change_nothing),
		cmocka_unit_test(
			test_device_calibrations_cross_as_a_message_and_bad_ones_are_refused),
		cmocka_unit_test(test_a_segment_holds_at_most_one_message_of_cells),
		cmocka_unit_test(test_remote_segments_load_back_from_the_store),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
