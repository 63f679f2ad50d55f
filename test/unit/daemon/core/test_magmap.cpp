// SPDX-License-Identifier: BSD-3-Clause
// The magnetic-field direction map (core/magmap): circular statistics of a cell, bilinear
// interpolation between cells, the fall-back to coarser levels, and the exact arithmetic of
// adding, removing and decaying contributions. Expected values come from the definitions
// (Mardia & Jupp 2000 §2.3: mean direction arg Σe^{iφ}, circular σ sqrt(−2 ln R)) and from the
// parameters the header documents, never from a previous run.
#include <cmath>
#include <vector>

#include "../../cmocka.hpp"
#include "core/magmap.hpp"

using namespace lodestone;

namespace
{

constexpr double kDeg = M_PI / 180.0;

double wrap(double a)
{
	return std::remainder(a, 2 * M_PI);
}

/// Circular σ from the resultant length of the given directions and weights (the definition).
double circ_sigma(const std::vector<double> &dirs)
{
	double c = 0, s = 0;
	for (double d : dirs) {
		c += std::cos(d), s += std::sin(d);
	}
	const double R = std::hypot(c, s) / static_cast<double>(dirs.size());
	return std::sqrt(-2 * std::log(R));
}

/// An observation at (x, y) with field direction @p dir, seen with the device pointing @p yaw.
MagObservation obs(double x, double y, double dir, double yaw = 0, std::uint32_t session = 1,
		   double weight = 1)
{
	MagObservation o;
	o.x = x, o.y = y;
	o.dir_rad = dir;
	o.magnitude_ut = 45;
	o.inclination_rad = 60 * kDeg;
	o.device_yaw_rad = yaw;
	o.session = session;
	o.weight = weight;
	return o;
}

/// Fill the finest cell (ix, iy) with @p n observations of direction @p dir from two device
/// headings (two yaw sectors: a trusted cell).
void fill_cell(MagMap &m, int ix, int iy, double dir, int n = 20, std::uint32_t session = 1)
{
	const double c = m.cell_m();
	for (int k = 0; k < n; k++) {
		m.add(obs((ix + 0.5) * c, (iy + 0.5) * c, dir, (k & 1) ? 0.1 : M_PI + 0.1,
			  session));
	}
}

} // namespace

static void test_cell_mean_of_179_and_minus_179_degrees_is_180_not_0(void **)
{
	MagCell c;
	for (double d : {179 * kDeg, -179 * kDeg}) {
		c.n += 1, c.c += std::cos(d), c.s += std::sin(d);
	}
	double mean = 0, sigma = 0;
	assert_true(MagMap::cell_direction(c, mean, sigma));
	expect_near(std::fabs(wrap(mean - M_PI)), 0, 1e-9);
	// two samples ±1° about the mean: R = cos 1°, σ = sqrt(−2 ln cos 1°) ≈ 1°
	expect_near(sigma, std::sqrt(-2 * std::log(std::cos(1 * kDeg))), 1e-9);

	// the same through the map: a cell fed 179° and −179° reads back 180°
	MagMap m;
	for (int k = 0; k < 10; k++) {
		m.add(obs(0.15, 0.15, 179 * kDeg, 0));
		m.add(obs(0.15, 0.15, -179 * kDeg, M_PI));
	}
	const MagLookup l = m.lookup(0.15, 0.15);
	assert_true(l.ok);
	assert_int_equal(l.level, 0);
	expect_near(std::fabs(wrap(l.mean_rad - M_PI)), 0, 1e-9);
}

static void test_cell_sigma_is_the_circular_standard_deviation(void **)
{
	// spreads from tight to wide, centred anywhere on the circle (across the wrap included)
	for (double centre : {0.0, 2.0, M_PI - 0.05, -3.0}) {
		for (double spread_deg : {0.5, 5.0, 20.0, 60.0}) {
			std::vector<double> dirs;
			for (int k = -3; k <= 3; k++) {
				dirs.push_back(centre + spread_deg * kDeg * k / 3.0);
			}
			MagCell c;
			for (double d : dirs) {
				c.n += 1, c.c += std::cos(d), c.s += std::sin(d);
			}
			double mean = 0, sigma = 0;
			assert_true(MagMap::cell_direction(c, mean, sigma));
			expect_near(wrap(mean - centre), 0, 1e-9);
			expect_near(sigma, circ_sigma(dirs), 1e-9);
		}
	}
	// directions evenly around the circle: no mean direction (R = 0), σ saturates large
	MagCell u;
	for (int k = 0; k < 4; k++) {
		u.n += 1, u.c += std::cos(k * M_PI / 2), u.s += std::sin(k * M_PI / 2);
	}
	double mean = 0, sigma = 0;
	assert_true(MagMap::cell_direction(u, mean, sigma));
	assert_true(sigma > 2.5);
	// an empty cell has no direction
	assert_false(MagMap::cell_direction(MagCell{}, mean, sigma));
}

static void test_counts_and_sums_are_the_observations_weights(void **)
{
	MagMap m;
	const double c = m.cell_m();
	assert_int_equal(m.cells(), 0);
	const std::uint64_t v0 = m.version();
	// 3 samples in cell (0, 0), 2 in (−1, 0) (negative coordinates floor), 1 of weight 2.5 in
	// (4, 7)
	const double mags[3] = {40, 45, 53};
	const double incs[3] = {55 * kDeg, 60 * kDeg, 62 * kDeg};
	for (int k = 0; k < 3; k++) {
		MagObservation o = obs(0.1 + 0.05 * k, 0.2, 0.3);
		o.magnitude_ut = mags[k];
		o.inclination_rad = incs[k];
		m.add(o);
	}
	m.add(obs(-0.01, 0.0, 0.3));
	m.add(obs(-0.29, 0.29, 0.3));
	m.add(obs(4 * c + 0.01, 7 * c + 0.01, 0.3, 0, 1, 2.5));
	assert_int_equal(m.cells(), 3);
	expect_near(m.total_weight(), 3 + 2 + 2.5, 1e-12);
	assert_true(m.version() == v0 + 6);

	const auto e = m.entries(); // sorted by (ix, iy)
	assert_int_equal(e.size(), 3);
	assert_int_equal(e[0].ix, -1);
	assert_int_equal(e[0].iy, 0);
	expect_near(e[0].cell.n, 2, 1e-12);
	assert_int_equal(e[1].ix, 0);
	assert_int_equal(e[1].iy, 0);
	assert_int_equal(e[2].ix, 4);
	assert_int_equal(e[2].iy, 7);
	expect_near(e[2].cell.n, 2.5, 1e-12);

	// magnitude and inclination sums give the sample mean and variance exactly
	const MagCell &z = e[1].cell;
	expect_near(z.n, 3, 1e-12);
	const double mm = (40 + 45 + 53) / 3.0;
	const double mv =
		((40 - mm) * (40 - mm) + (45 - mm) * (45 - mm) + (53 - mm) * (53 - mm)) / 3;
	expect_near(z.mag / z.n, mm, 1e-9);
	expect_near(z.mag2 / z.n - (z.mag / z.n) * (z.mag / z.n), mv, 1e-9);
	expect_near(z.inc / z.n, (incs[0] + incs[1] + incs[2]) / 3, 1e-12);
	// one session, one yaw sector
	assert_int_equal(z.sessions, 1);
	assert_int_equal(z.sectors, 1);
}

static void test_sessions_and_heading_sectors_are_counted_per_cell(void **)
{
	MagMap m;
	// device yaw in sector k of 8 (45° each, from 0), sessions 1, 2, 1, 3
	const double yaws[4] = {10 * kDeg, 100 * kDeg, -10 * kDeg, 190 * kDeg};
	const std::uint32_t ses[4] = {1, 2, 1, 3};
	for (int k = 0; k < 4; k++) {
		m.add(obs(0.1, 0.1, 0.5, yaws[k], ses[k]));
	}
	const MagCell c = m.entries()[0].cell;
	// 10° → sector 0, 100° → 2, −10° = 350° → 7, 190° → 4
	assert_int_equal(c.sectors, (1u << 0) | (1u << 2) | (1u << 7) | (1u << 4));
	// a session is counted each time the contributor changes: 1, 2, 1, 3 are four passes
	assert_int_equal(c.sessions, 4);
}

static void test_lookup_interpolates_bilinearly_between_cell_centres(void **)
{
	MagMap m;
	const double cell = m.cell_m();
	const double a = 20 * kDeg, b = 50 * kDeg;
	// a 2 × 2 block of trusted cells: a on the left column, b on the right
	fill_cell(m, 0, 0, a);
	fill_cell(m, 0, 1, a);
	fill_cell(m, 1, 0, b);
	fill_cell(m, 1, 1, b);
	const double floor = m.params().sigma_floor_deg * kDeg;
	for (double f : {0.0, 0.25, 0.5, 0.8}) {
		// between the centres of columns 0 and 1, at any height between the rows
		const double x = (0.5 + f) * cell, y = (0.5 + 0.37) * cell;
		const MagLookup l = m.lookup(x, y);
		assert_true(l.ok);
		assert_int_equal(l.level, 0);
		const double vc = (1 - f) * std::cos(a) + f * std::cos(b);
		const double vs = (1 - f) * std::sin(a) + f * std::sin(b);
		expect_near(wrap(l.mean_rad - std::atan2(vs, vc)), 0, 1e-9);
		// noise-free cells: σ is the blend's disagreement −2 ln R plus the floor
		const double R = std::hypot(vc, vs);
		expect_near(l.sigma_rad, std::sqrt(-2 * std::log(R) + floor * floor), 1e-9);
		expect_near(l.confidence, 1.0, 1e-9); // 20 samples, two headings, full weight
	}
	// at the cell centre the cell alone decides: its σ is the floor
	const MagLookup c = m.lookup(0.5 * cell, 0.5 * cell);
	expect_near(wrap(c.mean_rad - a), 0, 1e-9);
	expect_near(c.sigma_rad, floor, 1e-9);
}

// A field turning at g rad/m along x: over a position error of r (sqrt(var x + var y)), its
// direction spreads by r g / √2, which is what spread() reads off the map's four answers at ±r.
// A constant field does not spread; the spread is measured about the caller's direction, and
// across the ±π wrap.
static void test_spread_is_the_fields_turn_over_the_position_error(void **)
{
	const double g = 0.5, a = 170 * kDeg; // rad/m; the field at x = 0 (it wraps at x ≈ 0.35 m)
	MagMap ramp, flat;
	const double c = ramp.cell_m();
	for (int ix = -10; ix < 10; ix++) {
		for (int iy = -10; iy < 10; iy++) {
			fill_cell(ramp, ix, iy, wrap(a + g * (ix + 0.5) * c));
			fill_cell(flat, ix, iy, a);
		}
	}
	for (double x : {-0.9, 0.0, 0.35, 0.8}) {
		for (double r : {0.1, 0.3, 0.6}) {
			const double y = 0.2, at = ramp.lookup(x, y).mean_rad;
			// bilinear blends of unit vectors 0.15 rad apart follow the line to 0.1%
			expect_near(ramp.spread(x, y, r, 0.5, at), r * g / std::sqrt(2.0),
				    0.01 * r * g);
			expect_near(flat.spread(x, y, r, 0.5, a), 0, 1e-12);
			// about another direction: the RMS of the offsets, 0.2 rad more
			expect_near(flat.spread(x, y, r, 0.5, wrap(a + 0.2)), 0.2, 1e-12);
		}
	}
	expect_near(ramp.spread(0, 0, 0, 0.5, a), 0, 0);     // no position error
	expect_near(ramp.spread(50, 50, 0.3, 0.5, a), 0, 0); // nowhere the map answers
}

static void test_lookup_interpolates_across_the_wrap(void **)
{
	MagMap m;
	const double cell = m.cell_m();
	fill_cell(m, 0, 0, 170 * kDeg);
	fill_cell(m, 1, 0, -170 * kDeg);
	// halfway between the centres: 180°, not 0° (a linear blend of the angles would give 0°)
	const MagLookup l = m.lookup(1.0 * cell, 0.5 * cell);
	assert_true(l.ok);
	expect_near(std::fabs(wrap(l.mean_rad - M_PI)), 0, 1e-9);
}

static void test_confidence_grows_with_samples_and_heading_diversity(void **)
{
	const MagMap::Params p;
	MagMap m(p);
	const double cell = m.cell_m();
	// cell 0: 5 samples from two headings; cell 10: 20 from two; cell 20: 20 from one
	for (int k = 0; k < 5; k++) {
		m.add(obs(0.5 * cell, 0.5 * cell, 1.0, (k & 1) ? 0 : M_PI));
	}
	fill_cell(m, 10, 0, 1.0);
	for (int k = 0; k < 20; k++) {
		m.add(obs(20.5 * cell, 0.5 * cell, 1.0, 0.2));
	}
	const MagLookup few = m.lookup(0.5 * cell, 0.5 * cell);
	const MagLookup full = m.lookup(10.5 * cell, 0.5 * cell);
	const MagLookup one = m.lookup(20.5 * cell, 0.5 * cell);
	assert_true(few.ok && full.ok && one.ok);
	expect_near(few.confidence, 5 / p.full_confidence_n, 1e-9);
	expect_near(full.confidence, 1.0, 1e-9);
	// one heading only: a sensor-fixed residual cannot be told from the field, so the cell
	// counts half and its σ carries the one-sector term
	expect_near(one.confidence, 0.5, 1e-9);
	const double floor = p.sigma_floor_deg * kDeg, os = p.one_sector_sigma_deg * kDeg;
	expect_near(full.sigma_rad, floor, 1e-9);
	expect_near(one.sigma_rad, std::sqrt(os * os + floor * floor), 1e-9);
	// fewer than min_n samples: the cell does not count at all
	MagMap sparse(p);
	for (int k = 0; k + 1 < static_cast<int>(p.min_n); k++) {
		sparse.add(obs(0.5 * cell, 0.5 * cell, 1.0, k * 1.0));
	}
	assert_false(sparse.lookup(0.5 * cell, 0.5 * cell).ok);
}

static void test_lookup_falls_back_to_coarser_levels_with_a_wider_sigma(void **)
{
	const MagMap::Params p;
	MagMap m(p);
	const double cell = m.cell_m();
	const double dir = -2.0;
	fill_cell(m, 0, 0, dir); // data in [0, 0.3)² only
	const double floor = p.sigma_floor_deg * kDeg, lv = p.level_sigma_deg * kDeg;
	const MagLookup l0 = m.lookup(0.5 * cell, 0.5 * cell);
	assert_true(l0.ok);
	assert_int_equal(l0.level, 0);
	expect_near(l0.sigma_rad, floor, 1e-9);
	expect_near(l0.confidence, 1.0, 1e-9);
	for (int level = 1; level < p.levels; level++) {
		// The centre of cell (0, 0) of this level is the corner shared by four cells of the
		// level below, of which only (0, 0) holds data: bilinear weight 0.25, under the 0.35
		// a lookup needs, and finer levels have no data around it at all. So this level
		// answers, with the data's direction and σ grown by level × level_sigma; its
		// confidence is the support of its data (20 samples from two headings: full), the
		// coarseness being in σ already.
		const double x = cell * (1 << level) / 2;
		const MagLookup l = m.lookup(x, x);
		assert_true(l.ok);
		assert_int_equal(l.level, level);
		expect_near(wrap(l.mean_rad - dir), 0, 1e-9);
		expect_near(l.sigma_rad, std::sqrt(level * lv * level * lv + floor * floor), 1e-9);
		expect_near(l.confidence, 1.0, 1e-9);
	}
	// beyond the coarsest level's reach: nothing
	const double far = cell * (1 << (p.levels - 1)) * 5;
	assert_false(m.lookup(far, far).ok);
	assert_false(MagMap().lookup(0, 0).ok); // an empty map
}

static void test_lookup_fallback_is_used_only_where_the_fine_grid_is_empty(void **)
{
	MagMap m;
	const double cell = m.cell_m();
	fill_cell(m, 0, 0, 0.4);
	fill_cell(m, 1, 0, 0.4);
	// on a populated fine cell the answer is level 0, tighter and more confident than the
	// coarse answer just outside
	const MagLookup in = m.lookup(0.5 * cell, 0.5 * cell);
	const MagLookup out = m.lookup(1.0 * cell, 2.5 * cell);
	assert_true(in.ok && out.ok);
	assert_int_equal(in.level, 0);
	assert_true(out.level > 0);
	assert_true(out.sigma_rad > in.sigma_rad);
	assert_true(out.confidence < in.confidence);
}

static void test_a_thin_fine_cell_defers_to_the_better_supported_coarse_cell(void **)
{
	const MagMap::Params p;
	MagMap m(p);
	const double cell = m.cell_m();
	// fine cell (0, 0): 4 samples from one heading (confidence 4/20 * 1/2 = 0.1); its
	// neighbours inside the same 60 cm cell: 20 samples each from two headings
	for (int k = 0; k < 4; k++) {
		m.add(obs(0.5 * cell, 0.5 * cell, 0.3, 0.2));
	}
	fill_cell(m, 1, 0, 0.3);
	fill_cell(m, 0, 1, 0.3);
	const double x = 0.25 * cell; // nearer the thin cell's centre than any other
	const MagLookup any = m.lookup(x, x);
	assert_true(any.ok);
	assert_int_equal(any.level, 0);
	// asking for more confidence than the fine level has: the coarse level answers
	const MagLookup sure = m.lookup(x, x, 0.3);
	assert_true(sure.ok);
	assert_true(sure.level > 0);
	assert_true(sure.confidence >= 0.3);
	expect_near(wrap(sure.mean_rad - 0.3), 0, 1e-9);
	// asking for more than any level has: the most confident answer, which the caller rejects
	const MagLookup none = m.lookup(x, x, 1.01);
	assert_true(none.ok);
	assert_true(none.confidence < 1.01);
	assert_true(none.confidence >= sure.confidence);
}

static void test_removing_a_session_restores_the_direction_statistics(void **)
{
	MagMap m;
	// session 1: a field at 30° over a strip; session 2: a different field (a moved shelf)
	// over part of it
	for (int i = 0; i < 12; i++) {
		for (int k = 0; k < 6; k++) {
			m.add(obs(0.05 + 0.1 * i, 0.1, 30 * kDeg, (k & 1) ? 0.2 : 3.3, 1));
		}
	}
	const auto before = m.entries();
	std::vector<MagLookup> lb;
	lb.reserve(24);
	for (int i = 0; i < 24; i++) {
		lb.push_back(m.lookup(0.05 * i, 0.1));
	}
	const double total = m.total_weight();
	std::vector<MagObservation> s2;
	s2.reserve(31);
	for (int i = 0; i < 30; i++) {
		s2.push_back(obs(0.03 * i, 0.12, -100 * kDeg, 0.2, 2));
	}
	s2.push_back(obs(5.0, 5.0, 0, 0, 2)); // a cell only session 2 saw
	for (const auto &o : s2) {
		m.add(o);
	}
	assert_true(std::fabs(wrap(m.lookup(0.45, 0.1).mean_rad - 30 * kDeg)) > 10 * kDeg);
	// rollback: the same observations with negative weight
	for (auto o : s2) {
		o.weight = -o.weight;
		m.add(o);
	}
	expect_near(m.total_weight(), total, 1e-9);
	const auto after = m.entries();
	assert_int_equal(after.size(), before.size()); // session 2's own cell is gone again
	for (std::size_t i = 0; i < after.size(); i++) {
		assert_int_equal(after[i].ix, before[i].ix);
		assert_int_equal(after[i].iy, before[i].iy);
		const MagCell &a = after[i].cell, &b = before[i].cell;
		expect_near(a.n, b.n, 1e-9);
		expect_near(a.c, b.c, 1e-9);
		expect_near(a.s, b.s, 1e-9);
		expect_near(a.mag, b.mag, 1e-9);
		expect_near(a.mag2, b.mag2, 1e-6);
		expect_near(a.inc, b.inc, 1e-9);
		expect_near(a.inc2, b.inc2, 1e-9);
	}
	// session 2 added no new heading sector, so every lookup is as before
	for (int i = 0; i < 24; i++) {
		const MagLookup l = m.lookup(0.05 * i, 0.1);
		assert_true(l.ok == lb[static_cast<std::size_t>(i)].ok);
		expect_near(wrap(l.mean_rad - lb[static_cast<std::size_t>(i)].mean_rad), 0, 1e-9);
		expect_near(l.sigma_rad, lb[static_cast<std::size_t>(i)].sigma_rad, 1e-9);
		expect_near(l.confidence, lb[static_cast<std::size_t>(i)].confidence, 1e-9);
	}
}

static void test_decay_keeps_directions_and_lets_new_observations_take_over(void **)
{
	MagMap m;
	const double cell = m.cell_m();
	const double old_dir = 10 * kDeg, new_dir = 80 * kDeg;
	fill_cell(m, 0, 0, old_dir, 40);
	const MagLookup l0 = m.lookup(0.5 * cell, 0.5 * cell);
	const std::uint64_t v = m.version();
	m.decay(0.25); // n: 40 → 10
	assert_true(m.version() > v);
	expect_near(m.total_weight(), 10, 1e-9);
	const MagLookup l1 = m.lookup(0.5 * cell, 0.5 * cell);
	// a decayed cell points the same way with the same σ, but is trusted less
	expect_near(wrap(l1.mean_rad - l0.mean_rad), 0, 1e-12);
	expect_near(l1.sigma_rad, l0.sigma_rad, 1e-12);
	expect_near(l1.confidence, 10 / m.params().full_confidence_n, 1e-9);
	// the room was rearranged: 10 new samples now weigh as much as the 40 old ones
	fill_cell(m, 0, 0, new_dir, 10);
	const MagLookup l2 = m.lookup(0.5 * cell, 0.5 * cell);
	const double want = std::atan2(10 * std::sin(old_dir) + 10 * std::sin(new_dir),
				       10 * std::cos(old_dir) + 10 * std::cos(new_dir));
	expect_near(wrap(l2.mean_rad - want), 0, 1e-9);
	// decayed to nothing: the cell disappears
	for (int k = 0; k < 20; k++) {
		m.decay(0.5);
	}
	assert_int_equal(m.cells(), 0);
	assert_false(m.lookup(0.5 * cell, 0.5 * cell).ok);
}

static void test_put_rebuilds_the_coarse_levels_that_add_built(void **)
{
	// a map built by add() and a copy built cell by cell with put() answer every lookup alike,
	// coarse fall-backs (negative coordinates included) too
	MagMap a;
	for (int i = 0; i < 300; i++) {
		const double x = -2.0 + 0.0137 * i, y = 1.5 - 0.011 * i;
		a.add(obs(x, y, 0.002 * i - 1.0, 0.05 * i, 1 + i / 100));
	}
	MagMap b;
	for (const auto &e : a.entries()) {
		b.put(e.ix, e.iy, e.cell);
	}
	expect_near(b.total_weight(), a.total_weight(), 1e-9);
	int ok = 0;
	for (int ix = 0; - 4 + ix * 0.07 < 4; ix++) {
		const double x = -4 + ix * 0.07;
		for (int iy = 0; - 3 + iy * 0.09 < 4; iy++) {
			const double y = -3 + iy * 0.09;
			const MagLookup la = a.lookup(x, y), lb = b.lookup(x, y);
			assert_true(la.ok == lb.ok);
			if (la.ok) {
				ok++;
				assert_int_equal(la.level, lb.level);
				expect_near(wrap(la.mean_rad - lb.mean_rad), 0, 1e-9);
				expect_near(la.sigma_rad, lb.sigma_rad, 1e-9);
				expect_near(la.confidence, lb.confidence, 1e-9);
			}
		}
	}
	assert_true(ok > 100);
}

// ---- device hard iron (fit_hard_iron, remove_hard_iron) -------------------------------------

namespace
{

struct Quat {
	double w, x, y, z;
};

Quat qmul(const Quat &a, const Quat &b)
{
	return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
		a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
		a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
		a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}

// v rotated by q (q v q*), the sandwich product: independent of the library's matrix
void qrot(const Quat &q, const double v[3], double out[3])
{
	const Quat p = qmul(qmul(q, Quat{0, v[0], v[1], v[2]}), Quat{q.w, -q.x, -q.y, -q.z});
	out[0] = p.x, out[1] = p.y, out[2] = p.z;
}

// attitude F_DEV -> F_AR: yaw about z after pitch about x
Quat attitude(double yaw, double pitch)
{
	const Quat qz{std::cos(yaw / 2), 0, 0, std::sin(yaw / 2)};
	const Quat qx{std::cos(pitch / 2), std::sin(pitch / 2), 0, 0};
	return qmul(qz, qx);
}

// The F_BEAC field (µT) at cell (ix, iy): 22 µT horizontal in a direction that changes from cell
// to cell, 40 µT down.
void field_at(int ix, int iy, double f[3])
{
	const double dir = 0.4 + 0.3 * std::sin(1.3 * ix) + 0.2 * std::cos(0.7 * iy);
	f[0] = 22 * std::cos(dir), f[1] = 22 * std::sin(dir), f[2] = -40;
}

// What a device with hard iron b reads at cell (ix, iy) held at (yaw, pitch), with θ_AR→BEAC.
MagObservation reading(int ix, int iy, double yaw, double pitch, double theta, const double b[3])
{
	MagObservation o;
	o.x = (ix + 0.5) * 0.3, o.y = (iy + 0.5) * 0.3;
	double f[3], fa[3];
	field_at(ix, iy, f);
	// F_AR = Rz(−θ) F_BEAC, then F_DEV = q* F_AR q
	const Quat back{std::cos(-theta / 2), 0, 0, std::sin(-theta / 2)};
	qrot(back, f, fa);
	const Quat q = attitude(yaw, pitch);
	double fd[3];
	qrot(Quat{q.w, -q.x, -q.y, -q.z}, fa, fd);
	for (int k = 0; k < 3; k++) {
		o.dev[k] = fd[k] + b[k];
	}
	o.q[0] = q.w, o.q[1] = q.x, o.q[2] = q.y, o.q[3] = q.z;
	o.theta = theta;
	o.session = 1;
	return o;
}

} // namespace

static void test_hard_iron_fit_recovers_a_device_fixed_offset(void **)
{
	const double b[3] = {1.7, -0.8, 0.4};
	std::vector<MagObservation> obs;
	// 12 cells where the phone turns (yaw over 270°, two pitches), 30 walked through at one
	// attitude (they say nothing about b), θ = 0.6 rad
	for (int c = 0; c < 12; c++) {
		for (int k = 0; k < 24; k++) {
			obs.push_back(
				reading(c, 2 * c, 0.2 * c + k * 0.2, k % 2 ? 0.4 : 1.45, 0.6, b));
		}
	}
	for (int c = 0; c < 30; c++) {
		for (int k = 0; k < 10; k++) {
			obs.push_back(reading(40 + c, -c, 1.0, 1.4, 0.6, b));
		}
	}
	const HardIronFit f = fit_hard_iron(obs, 0.3, 1e-6);
	for (int k = 0; k < 3; k++) {
		expect_near(f.b[k], b[k], 1e-6);
	}
	assert_int_equal(f.cells, 12);
	assert_int_equal(f.observations, 12 * 24);
	assert_true(f.rms_before > 0.5 && f.rms_after < 1e-6);
	assert_true(f.info[0] > 10); // every axis observed: the phone turned and tilted

	// 10% of the samples disturbed by a 17 µT field: plain least squares moves b by 1.5 µT
	// (4° of a 22 µT horizontal field); the Huber weights keep it within 0.25 µT (0.6°)
	std::vector<MagObservation> noisy = obs;
	for (std::size_t i = 0; i < noisy.size(); i += 10) {
		noisy[i].dev[0] += 15;
		noisy[i].dev[2] -= 9;
	}
	const HardIronFit g = fit_hard_iron(noisy, 0.3);
	const HardIronFit plain = fit_hard_iron(noisy, 0.3, 5, 1e9);
	double err = 0, plain_err = 0;
	for (int k = 0; k < 3; k++) {
		expect_near(g.b[k], b[k], 0.25);
		err += (g.b[k] - b[k]) * (g.b[k] - b[k]);
		plain_err += (plain.b[k] - b[k]) * (plain.b[k] - b[k]);
	}
	assert_true(plain_err > 1.0 && err < plain_err / 16);
}

static void test_hard_iron_is_not_fitted_from_one_attitude_per_cell(void **)
{
	// every cell walked through once at one attitude: b and the cells' fields cannot be told
	// apart, and the ridge keeps b at 0
	const double b[3] = {3, 2, 1};
	std::vector<MagObservation> obs;
	for (int c = 0; c < 50; c++) {
		for (int k = 0; k < 10; k++) {
			obs.push_back(reading(c, 0, 0.1 * c, 1.4, 0.2, b));
		}
	}
	const HardIronFit f = fit_hard_iron(obs, 0.3);
	assert_int_equal(f.cells, 0);
	for (int k = 0; k < 3; k++) {
		expect_near(f.b[k], 0, 1e-9);
	}
	// observations that do not carry what they were computed from are skipped
	std::vector<MagObservation> bare(5);
	assert_int_equal(fit_hard_iron(bare, 0.3).observations, 0);
}

static void test_removing_hard_iron_gives_the_fields_direction_magnitude_and_inclination(void **)
{
	const double b[3] = {2.5, 0.6, -0.7};
	for (double yaw : {-2.0, 0.3, 1.9}) {
		const MagObservation o = reading(3, -4, yaw, 1.3, -1.1, b);
		const MagObservation c = remove_hard_iron(o, b);
		double f[3];
		field_at(3, -4, f);
		const double h = std::hypot(f[0], f[1]);
		expect_near(wrap(c.dir_rad - std::atan2(f[1], f[0])), 0, 1e-12);
		expect_near(c.magnitude_ut, std::sqrt(h * h + f[2] * f[2]), 1e-12);
		expect_near(c.inclination_rad, std::atan2(-f[2], h), 1e-12);
		for (int k = 0; k < 3; k++) {
			expect_near(c.dev[k], o.dev[k] - b[k], 1e-12);
		}
		assert_true(c.x == o.x && c.y == o.y && c.session == o.session);
	}
	// without the sample's attitude there is nothing to recompute
	MagObservation bare;
	bare.dir_rad = 0.7;
	assert_true(remove_hard_iron(bare, b).dir_rad == 0.7);
}

static void test_a_calibration_matches_the_nearest_platform_bias_within_reach(void **)
{
	MagMap m;
	const double none[3] = {0, 0, 0};
	assert_null(m.find_calibration(none, 100));
	DeviceCalibration a, c;
	a.platform_bias[0] = -53, a.platform_bias[1] = 26.5, a.platform_bias[2] = -97;
	a.hard_iron[0] = 1.7;
	c.platform_bias[0] = 1.1, c.platform_bias[1] = 20.9, c.platform_bias[2] = -47;
	c.hard_iron[0] = 2.2;
	m.add_calibration(a);
	m.add_calibration(c);
	const double near_a[3] = {-52, 27.5, -96}; // 1.7 µT from a
	const DeviceCalibration *f = m.find_calibration(near_a, 5);
	assert_non_null(f);
	assert_true(f->hard_iron[0] == 1.7);
	assert_null(m.find_calibration(near_a, 1.5));
	const double near_c[3] = {1.1, 20.9, -44};
	assert_true(m.find_calibration(near_c, 5)->hard_iron[0] == 2.2);
	assert_null(m.find_calibration(none, 5)); // another device altogether
}

static void test_a_device_gets_its_own_calibration_or_an_unattributed_one_never_anothers(void **)
{
	MagMap m;
	DeviceCalibration mine, other, anyone;
	for (auto *c : {&mine, &other, &anyone}) {
		c->platform_bias[0] = 31, c->platform_bias[1] = -18, c->platform_bias[2] = 24.5;
	}
	other.platform_bias[0] = 30; // nearer the query than mine
	mine.hard_iron[0] = 1, other.hard_iron[0] = 2, anyone.hard_iron[0] = 3;
	mine.device = "phone-a", other.device = "phone-b:2";
	const double pb[3] = {30.2, -18, 24.5};
	m.add_calibration(other);
	assert_null(m.find_calibration(pb, 5, "phone-a"));         // phone-b's is not phone-a's
	assert_true(m.find_calibration(pb, 5)->hard_iron[0] == 2); // without a device: any
	m.add_calibration(anyone);
	assert_true(m.find_calibration(pb, 5, "phone-a")->hard_iron[0] == 3); // unattributed
	m.add_calibration(mine);
	assert_true(m.find_calibration(pb, 5, "phone-a")->hard_iron[0] == 1); // its own first
	assert_true(m.find_calibration(pb, 5, "phone-b:2")->hard_iron[0] == 2);
	assert_true(m.find_calibration(pb, 5, "phone-b")->hard_iron[0] == 3); // not its ":2"
	assert_null(m.find_calibration(pb, 0.1, "phone-a")); // and only within reach
}

static void test_an_unmatched_state_takes_the_mean_of_the_devices_other_calibrations(void **)
{
	// What a platform's recalibration leaves of a phone's residual: the mean of the device's
	// own calibrations in other states, by their observations; never another device's, nor
	// an unattributed one, for a known device; all of them for a replay that knows none.
	MagMap m;
	double b[3] = {9, 9, 9};
	assert_int_equal(m.mean_calibration("phone-a", b), 0);
	assert_int_equal(m.mean_calibration("", b), 0);
	assert_true(b[0] == 9 && b[1] == 9 && b[2] == 9); // untouched
	DeviceCalibration a1, a2, other, anyone;
	a1.device = a2.device = "phone-a", other.device = "phone-b";
	a1.hard_iron[0] = 2.0, a1.hard_iron[1] = -1.0, a1.observations = 300;
	a2.hard_iron[0] = 3.0, a2.hard_iron[1] = 1.0, a2.observations = 100;
	a2.platform_bias[0] = 55; // another state altogether
	other.hard_iron[0] = -8, other.observations = 1000;
	anyone.hard_iron[2] = 4; // an old file's: no observations known, counts as one
	for (const auto &c : {a1, other, anyone, a2}) {
		m.add_calibration(c);
	}
	assert_int_equal(m.mean_calibration("phone-a", b), 2);
	expect_near(b[0], (300 * 2.0 + 100 * 3.0) / 400, 1e-12);
	expect_near(b[1], (300 * -1.0 + 100 * 1.0) / 400, 1e-12);
	expect_near(b[2], 0, 1e-12);
	assert_int_equal(m.mean_calibration("phone-b", b), 1);
	expect_near(b[0], -8, 1e-12);
	b[0] = b[1] = b[2] = 9;
	assert_int_equal(m.mean_calibration("phone-c", b), 0); // none of its own: none
	assert_true(b[0] == 9);
	assert_int_equal(m.mean_calibration("", b), 4);
	expect_near(b[0], (600 + 300 - 8000) / 1401.0, 1e-12);
	expect_near(b[2], 4 / 1401.0, 1e-12);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_cell_mean_of_179_and_minus_179_degrees_is_180_not_0),
		cmocka_unit_test(
			test_a_device_gets_its_own_calibration_or_an_unattributed_one_never_anothers),
		cmocka_unit_test(test_cell_sigma_is_the_circular_standard_deviation),
		cmocka_unit_test(test_counts_and_sums_are_the_observations_weights),
		cmocka_unit_test(test_sessions_and_heading_sectors_are_counted_per_cell),
		cmocka_unit_test(test_lookup_interpolates_bilinearly_between_cell_centres),
		cmocka_unit_test(test_spread_is_the_fields_turn_over_the_position_error),
		cmocka_unit_test(test_lookup_interpolates_across_the_wrap),
		cmocka_unit_test(test_confidence_grows_with_samples_and_heading_diversity),
		cmocka_unit_test(test_lookup_falls_back_to_coarser_levels_with_a_wider_sigma),
		cmocka_unit_test(test_lookup_fallback_is_used_only_where_the_fine_grid_is_empty),
		cmocka_unit_test(test_a_thin_fine_cell_defers_to_the_better_supported_coarse_cell),
		cmocka_unit_test(test_removing_a_session_restores_the_direction_statistics),
		cmocka_unit_test(test_decay_keeps_directions_and_lets_new_observations_take_over),
		cmocka_unit_test(test_put_rebuilds_the_coarse_levels_that_add_built),
		cmocka_unit_test(test_hard_iron_fit_recovers_a_device_fixed_offset),
		cmocka_unit_test(test_hard_iron_is_not_fitted_from_one_attitude_per_cell),
		cmocka_unit_test(
			test_removing_hard_iron_gives_the_fields_direction_magnitude_and_inclination),
		cmocka_unit_test(test_a_calibration_matches_the_nearest_platform_bias_within_reach),
		cmocka_unit_test(
			test_an_unmatched_state_takes_the_mean_of_the_devices_other_calibrations),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
