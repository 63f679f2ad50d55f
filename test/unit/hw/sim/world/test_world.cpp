// SPDX-License-Identifier: BSD-3-Clause
// The world model against physics and the paper: field formulas, floor geometry, walkers,
// VIO and magnetometer error models, scenario files, and the shipped sites' Fig. 7 statistics.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "../../../cmocka.hpp"
#include "world.hpp"

using namespace lodestone::world;

namespace
{

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

const char *kRoom = "lodestone-scenario 1\n"
		    "name box\n"
		    "floor 0 0 10 6\n"
		    "beacon 1 0 0 2.5\n"
		    "beacon 2 10 0 2.5\n"
		    "beacon 3 10 6 2.5\n"
		    "beacon 4 0 6 2.5\n"
		    "wall 5 0 5 2.5 height 2.8 nlos 0.4 loss 6\n"
		    "wall 2 4 4 4 height 1.2 nlos 0.1 loss 2\n"
		    "points line 1 3 9 3 2\n"
		    "points line 1 1 1 5 2\n"
		    "earth total_ut 50 inclination_deg 60 north_deg 30\n";

double angle_diff(double a, double b)
{
	return std::fabs(std::remainder(a - b, 2 * kPi));
}

} // namespace

static void test_dipole_field_on_axis_and_equator_follows_jackson(void **)
{
	// m along z, 1 A·m²: on the axis B = μ0/4π 2m/r³, on the equator −μ0/4π m/r³
	const Dipole d{0, 0, 0, 0, 0, 1, 0};
	for (double r : {0.5, 1.0, 2.0, 4.0}) {
		const Vec3 a = MagneticField::dipole_field(d, 0, 0, r);
		expect_near(a.z, 0.1 * 2 / (r * r * r), 1e-12);
		expect_near(a.x, 0, 1e-12);
		const Vec3 e = MagneticField::dipole_field(d, r, 0, 0);
		expect_near(e.z, -0.1 / (r * r * r), 1e-12);
		expect_near(e.x, 0, 1e-12);
	}
}

static void test_long_rod_field_is_the_two_dimensional_line_dipole(void **)
{
	// λ = (3, -2) A·m²/m from z = -500 to 500: B = μ0/2π (2 (λ·ρ̂) ρ̂ − λ) / ρ²
	const Rod r{1, 2, -500, 500, 3, -2, 0.05, 0};
	for (int ia = 0; ia * 0.7 < 2 * kPi; ia++) {
		const double a = ia * 0.7;
		const double rho = 1.5, ux = std::cos(a), uy = std::sin(a);
		const Vec3 b = MagneticField::rod_field(r, 1 + rho * ux, 2 + rho * uy, 1.3);
		const double ld = 3 * ux - 2 * uy;
		// the rod's finite length leaves a relative (ρ/L)²/2 ~ 5e-6
		const double bx = 0.2 * (2 * ld * ux - 3) / (rho * rho);
		const double by = 0.2 * (2 * ld * uy + 2) / (rho * rho);
		const double tol = 2e-5 * std::hypot(bx, by);
		expect_near(b.x, bx, tol);
		expect_near(b.y, by, tol);
		expect_near(b.z, 0, tol);
	}
}

static void test_finite_rod_field_equals_the_sum_of_its_dipoles(void **)
{
	const Rod r{0, 0, -0.5, 3.0, 40, 25, 0.05, 0};
	const int n = 20000;
	const double dz = (r.z1 - r.z0) / n;
	for (const auto &p :
	     std::vector<Vec3>{{1.2, 0.3, 1.3}, {-0.6, 2.0, 0.2}, {0.4, -0.4, 3.5}}) {
		Vec3 sum;
		for (int i = 0; i < n; i++) {
			const Dipole d{0, 0, r.z0 + (i + 0.5) * dz, r.lx * dz, r.ly * dz, 0, 0};
			const Vec3 b = MagneticField::dipole_field(d, p.x, p.y, p.z);
			sum.x += b.x, sum.y += b.y, sum.z += b.z;
		}
		const Vec3 b = MagneticField::rod_field(r, p.x, p.y, p.z);
		const double scale = std::fabs(sum.x) + std::fabs(sum.y) + std::fabs(sum.z);
		expect_near(b.x, sum.x, 1e-4 * scale);
		expect_near(b.y, sum.y, 1e-4 * scale);
		expect_near(b.z, sum.z, 1e-4 * scale);
	}
}

static void test_earth_field_has_its_strength_inclination_and_north(void **)
{
	const Scenario sc = parse_scenario(kRoom, "box.scn");
	const MagneticField f(sc.earth, {}, {});
	const Vec3 b = f.at(3, 3, 1.3);
	expect_near(std::sqrt(b.x * b.x + b.y * b.y + b.z * b.z), 50, 1e-9);
	expect_near(std::atan2(-b.z, std::hypot(b.x, b.y)), 60 * kDeg, 1e-12);
	expect_near(f.direction(3, 3, 1.3), 30 * kDeg, 1e-12);
}

static void test_walls_make_links_nlos_only_below_their_top(void **)
{
	const Scenario sc = parse_scenario(kRoom, "box.scn");
	const Site site(sc);
	// through the full wall at x = 5
	const Obstruction o = site.link({3, 1, 1.3}, {7, 1, 1.3});
	assert_int_equal(o.count, 1);
	expect_near(o.nlos_mean_m, 0.4, 1e-12);
	expect_near(o.loss_db, 6, 1e-12);
	// over the 1.2 m partition at y = 4 (the line passes it at 1.3 .. 2.5 m): clear
	assert_int_equal(site.link({3, 3, 1.3}, {3, 6, 2.5}).count, 0);
	// under its top
	assert_int_equal(site.link({3, 3, 0.8}, {3, 5, 0.9}).count, 1);
	// walkers cannot cross either
	assert_false(site.walkable({3, 1}, {7, 1}));
	assert_false(site.walkable({3, 3.5}, {3, 4.5}));
	assert_true(site.walkable({1, 3}, {9, 3}));
}

static void test_scenario_errors_name_file_line_and_keyword(void **)
{
	const struct {
		const char *text, *want;
	} bad[] = {
		{"name x\n", "box.scn:1: expected the header"},
		{"lodestone-scenario 1\nbeacon 1 2 3\n", "box.scn:2: beacon: expected 4 values"},
		{"lodestone-scenario 1\nfloor 0 0 1 x\n",
		 "box.scn:2: floor: expected a number, got 'x'"},
		{"lodestone-scenario 1\nwall 0 0 1 1 hieght 2\n",
		 "box.scn:2: wall: unknown option 'hieght'"},
		{"lodestone-scenario 1\nbogus 1\n", "box.scn:2: bogus: unknown keyword"},
		{"lodestone-scenario 1\nbeacon 1 0 0 0\nbeacon 1 1 1 1\n",
		 "box.scn:3: beacon: beacon id 1 given twice"},
		{"lodestone-scenario 1\nname a\nfloor 0 0 5 5\nbeacon 1 0 0 2\n",
		 "needs name, floor, at least one beacon and two test points"},
		{"lodestone-scenario 1\nvio restarts_per_min -1\n",
		 "box.scn:2: vio: jumps_per_min, restarts_per_min and start_limited_s must be 0"},
	};
	for (const auto &b : bad) {
		try {
			(void)parse_scenario(b.text, "box.scn");
			fail_msg("accepted: %s", b.text);
		} catch (const ScenarioError &e) {
			if (std::string(e.what()).find(b.want) == std::string::npos) {
				fail_msg("'%s' does not say '%s'", e.what(), b.want);
			}
		}
	}
	// test points that cannot be walked between
	const std::string cut = std::string(kRoom) + "wall 0 2 10 2 nlos 0.3 loss 6\n";
	try {
		const Scenario sc = parse_scenario(cut, "cut.scn");
		const Site site(sc);
		fail_msg("a floor cut in two was accepted");
	} catch (const ScenarioError &e) {
		assert_non_null(std::strstr(e.what(), "connected walk graph"));
	}
}

static void test_every_shipped_scenario_loads_and_walks(void **)
{
	for (const auto &name : scenario_names()) {
		const Scenario sc = load_scenario(find_scenario(name));
		assert_string_equal(sc.name.c_str(), name.c_str());
		World w(sc, 1);
		assert_true(w.site().points().size() >= 2);
		const Trajectory t = w.walk(0, 20, true);
		for (const auto &s : t.samples()) {
			assert_true(w.site().on_floor(s.x, s.y));
		}
	}
	const Scenario cafe = load_scenario(find_scenario("cafe"));
	const Scenario office = load_scenario(find_scenario("office"));
	const Scenario large = load_scenario(find_scenario("large"));
	// the paper's sites (§V) and the larger floor
	expect_near(cafe.area_m2(), 145, 1);
	assert_int_equal(cafe.beacons.size(), 5);
	expect_near(office.area_m2(), 400, 1);
	assert_int_equal(office.beacons.size(), 10);
	expect_near(large.area_m2(), 2000, 100);
	assert_int_equal(large.beacons.size(), 30);
}

static void test_walkers_keep_pace_stop_at_points_and_hold_the_phone_up(void **)
{
	const Scenario sc = load_scenario(find_scenario("cafe"));
	const Site site(sc);
	for (std::uint64_t seed = 1; seed <= 4; seed++) {
		const Trajectory t(site, 120, seed);
		// paper §V: 4-5 km/h between points
		expect_near(t.speed_mps(), 4.5 / 3.6, 0.5 / 3.6 + 1e-9);
		double top = 0;
		for (const auto &s : t.samples()) {
			top = std::fmax(top, s.speed);
			assert_true(s.z >= sc.walkers.height_m_min - 0.05 &&
				    s.z <= sc.walkers.height_m_max + 0.05);
			// camera facing forward and somewhat down, never at the floor or the sky
			assert_true(s.down > -10 * kDeg && s.down < 70 * kDeg);
		}
		expect_near(top, t.speed_mps(), 1e-9);
		// at least a second at every test point, standing there
		assert_true(t.stops().size() > 10);
		for (std::size_t i = 0; i + 1 < t.stops().size(); i++) {
			const Stop &st = t.stops()[i];
			assert_true(st.t1 - st.t0 >= sc.walkers.stop_s_min - 1e-9);
			const TruthSample a = t.at(st.t0 + 0.01), b = t.at(st.t1 - 0.01);
			const Point2 &p = site.points()[static_cast<std::size_t>(st.point)];
			assert_true(std::hypot(a.x - p.x, a.y - p.y) < 0.05);
			assert_true(std::hypot(b.x - p.x, b.y - p.y) < 0.05);
		}
	}
}

static void test_vio_reads_098_of_distance_with_005_spread(void **)
{
	// paper §III: distance read as N(0.98 δd, (0.05 δd)²) across traces
	const Scenario sc = load_scenario(find_scenario("cafe"));
	World w(sc, 7);
	const Trajectory t = w.walk(0, 60);
	std::vector<double> ratio;
	for (std::uint64_t k = 0; k < 300; k++) {
		const PhoneSession ps = w.session(0, t, 0, 30, k);
		if (ps.jumps || !ps.restarts.empty()) {
			continue;
		}
		double dv = 0, dt = 0;
		for (std::size_t i = 60; i < ps.vio.size(); i += 60) {
			const auto &a = ps.vio[i - 60], &b = ps.vio[i];
			const auto &ta = ps.truth[i - 60], &tb = ps.truth[i];
			dv += std::hypot(b.px - a.px, b.py - a.py);
			dt += std::hypot(tb.x - ta.x, tb.y - ta.y);
		}
		ratio.push_back(dv / dt);
	}
	double m = 0, v = 0;
	for (double r : ratio) {
		m += r;
	}
	m /= static_cast<double>(ratio.size());
	for (double r : ratio) {
		v += (r - m) * (r - m);
	}
	v /= static_cast<double>(ratio.size() - 1);
	expect_near(m, 0.98, 0.01);
	expect_near(std::sqrt(v), 0.05, 0.01);
}

static void test_vio_frame_maps_to_the_building_by_the_true_theta_and_scale(void **)
{
	// X_BEAC = R(θ) X_AR / s + T: every VIO displacement, rotated by the truth θ and divided
	// by the session's scale, is the true displacement (up to jitter and drift increments)
	const Scenario sc = load_scenario(find_scenario("office"));
	World w(sc, 3);
	const Trajectory t = w.walk(0, 40);
	const PhoneSession ps = w.session(0, t, 5, 35, 1);
	for (std::size_t i = 6; i < ps.vio.size(); i += 6) {
		const auto &a = ps.vio[i - 6], &b = ps.vio[i];
		const double th = ps.truth[i].theta, c = std::cos(th), s = std::sin(th);
		const double dx = (c * (b.px - a.px) - s * (b.py - a.py)) / ps.scale;
		const double dy = (s * (b.px - a.px) + c * (b.py - a.py)) / ps.scale;
		const double jump = std::hypot(b.px - a.px, b.py - a.py);
		const bool restart = std::any_of(ps.restarts.begin(), ps.restarts.end(),
						 [&](double r) { return r > a.t && r <= b.t; });
		if (jump > 0.3 || restart) {
			continue; // a relocalization jump, or a new F_AR
		}
		expect_near(dx, ps.truth[i].x - ps.truth[i - 6].x, 0.012);
		expect_near(dy, ps.truth[i].y - ps.truth[i - 6].y, 0.012);
	}
}

// Yaw of R_a · R_b⁻¹ for unit quaternions a, b (w, x, y, z): the turn about z between two
// frames that report one device attitude.
static double frame_turn(const VioSample &a, const VioSample &b)
{
	// q = a ⊗ b*
	const double w = a.qw * b.qw + a.qx * b.qx + a.qy * b.qy + a.qz * b.qz;
	const double x = -a.qw * b.qx + a.qx * b.qw - a.qy * b.qz + a.qz * b.qy;
	const double y = -a.qw * b.qy + a.qx * b.qz + a.qy * b.qw - a.qz * b.qx;
	const double z = -a.qw * b.qz - a.qx * b.qy + a.qy * b.qx + a.qz * b.qw;
	return std::atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z));
}

static void test_vio_restart_starts_a_new_frame_at_the_phone(void **)
{
	// An AR session restart: the next sample is at the new F_AR's origin, tracking is limited
	// for start_limited_s, the truth θ jumps, and the attitudes either side differ by the
	// frames' turn about z (R_new←old = Rz(θ_old − θ_new)); within each frame displacements
	// still map to the building by that frame's θ and the session's scale.
	Scenario sc = load_scenario(find_scenario("office"));
	sc.vio.restarts_per_min = 6;
	sc.vio.jumps_per_min = 0;
	World w(sc, 4);
	const Trajectory t = w.walk(0, 130);
	int seen = 0;
	for (std::uint64_t k = 0; k < 4; k++) {
		const PhoneSession ps = w.session(0, t, 5, 125, k);
		assert_true(ps.restarts.size() >= 3);
		for (double tr : ps.restarts) {
			std::size_t i = 0;
			while (ps.vio[i].t < tr) {
				i++;
			}
			assert_true(i > 0 && ps.vio[i].t == tr);
			const VioSample &a = ps.vio[i - 1], &b = ps.vio[i];
			assert_true(std::hypot(std::hypot(b.px, b.py), b.pz) < 0.02);
			assert_true(b.limited);
			const double d =
				std::remainder(ps.truth[i].theta - ps.truth[i - 1].theta, 2 * kPi);
			// up to the attitude noise (0.3° per angle, in both samples) and what the
			// phone turned in the 1/60 s between them
			const double turned = angle_diff(t.at(b.t).yaw, t.at(a.t).yaw);
			expect_near(std::remainder(frame_turn(b, a) + d, 2 * kPi), 0,
				    2 * kDeg + turned);
			const auto later =
				std::upper_bound(ps.restarts.begin(), ps.restarts.end(), tr);
			const double until =
				std::fmin(tr + 0.6, later == ps.restarts.end() ? 1e300 : *later);
			for (std::size_t j = i; j < ps.vio.size() && ps.vio[j].t < until; j++) {
				assert_int_equal(ps.vio[j].limited,
						 ps.vio[j].t < tr + sc.vio.start_limited_s);
			}
			seen++;
		}
		for (std::size_t i = 6; i < ps.vio.size(); i += 6) {
			const auto &a = ps.vio[i - 6], &b = ps.vio[i];
			bool across = false;
			for (double tr : ps.restarts) {
				across = across || (tr > a.t && tr <= b.t);
			}
			if (across) {
				continue;
			}
			const double th = ps.truth[i].theta, c = std::cos(th), s = std::sin(th);
			const double dx = (c * (b.px - a.px) - s * (b.py - a.py)) / ps.scale;
			const double dy = (s * (b.px - a.px) + c * (b.py - a.py)) / ps.scale;
			expect_near(dx, ps.truth[i].x - ps.truth[i - 6].x, 0.012);
			expect_near(dy, ps.truth[i].y - ps.truth[i - 6].y, 0.012);
		}
	}
	assert_true(seen >= 12);
	// none at a rate of zero
	sc.vio.restarts_per_min = 0;
	World w0(sc, 4);
	assert_true(w0.session(0, t, 5, 125, 0).restarts.empty());
}

static void test_vio_heading_drift_grows_as_the_square_root_of_time(void **)
{
	// paper §III: the heading error between updates δt apart is N(0, δt σθ²); standing
	// still (no turns), after T seconds its spread is σθ √T
	Scenario sc = load_scenario(find_scenario("cafe"));
	sc.idle = true;
	sc.vio.jumps_per_min = 0;
	sc.vio.restarts_per_min = 0;
	World w(sc, 5);
	const Trajectory t = w.walk(0, 70);
	double sum2 = 0;
	int n = 0;
	for (std::uint64_t k = 0; k < 200; k++) {
		const PhoneSession ps = w.session(0, t, 0, 60, k);
		const double d = std::remainder(ps.truth.back().theta - ps.theta0, 2 * kPi);
		// turning in place (looking around) adds the gyro scale error on top
		sum2 += d * d;
		n++;
	}
	const double sigma = std::sqrt(sum2 / n) / kDeg;
	const double expect = sc.vio.drift_deg_sqrt_s * std::sqrt(60.0);
	assert_true(sigma > 0.8 * expect && sigma < 1.6 * expect);
}

// Field direction in F_BEAC from each magnetometer sample, rotated by the VIO attitude of
// the nearest sample in time and then by the true θ (angle errors to the true field [deg]).
static std::vector<double> mag_direction_errors(const World &w, const Trajectory &t,
						const PhoneSession &ps)
{
	std::vector<double> err;
	std::size_t v = 0;
	for (const auto &m : ps.mag) {
		while (v + 1 < ps.vio.size() &&
		       std::fabs(ps.vio[v + 1].t - m.t) <= std::fabs(ps.vio[v].t - m.t)) {
			v++;
		}
		const auto &q = ps.vio[v];
		const double b[3] = {m.bx, m.by, m.bz};
		// v' = q v q*
		const double tx = 2 * (q.qy * b[2] - q.qz * b[1]);
		const double ty = 2 * (q.qz * b[0] - q.qx * b[2]);
		const double tz = 2 * (q.qx * b[1] - q.qy * b[0]);
		const double ax = b[0] + q.qw * tx + (q.qy * tz - q.qz * ty);
		const double ay = b[1] + q.qw * ty + (q.qz * tx - q.qx * tz);
		const double phi = std::atan2(ay, ax) + ps.truth[v].theta;
		const TruthSample s = t.at(m.t);
		err.push_back(angle_diff(phi, w.field().direction(s.x, s.y, s.z)) / kDeg);
	}
	return err;
}

static void test_magnetometer_rotated_by_vio_gives_the_field_direction(void **)
{
	// paper §IV Steps 1-3: the device-frame field rotated into F_AR by the VIO attitude and
	// then by θ is the building's field direction there. With a perfect magnetometer only the
	// attitude's age (half a VIO period of turning) separates them ...
	Scenario sc = load_scenario(find_scenario("cafe"));
	sc.mag.noise_ut = 0;
	sc.vio.attitude_deg = 0;
	World w(sc, 2);
	const Trajectory t = w.walk(0, 30);
	const PhoneSession clean = make_session(sc, w.field(), t, PhoneHardware{}, 0, 30, 9);
	const auto e0 = mag_direction_errors(w, t, clean);
	assert_true(percentile(e0, 0.5) < 0.5);
	assert_true(percentile(e0, 0.95) < 2.0);
	// ... and the phone's residual hard and soft iron (up to 3 µT against ~21 µT horizontal)
	// turn it by a few degrees, more when the phone points badly for its offset
	World w2(load_scenario(find_scenario("cafe")), 2);
	const PhoneSession real = w2.session(0, t, 0, 30, 1);
	const auto e1 = mag_direction_errors(w2, t, real);
	assert_true(percentile(e1, 0.5) < 8.0);
	assert_true(percentile(e1, 0.95) < 20.0);
}

static void test_shipped_fields_match_the_papers_figure_7(void **)
{
	// §V-A1: across 30 cm the direction changes <= 3° for half of the location pairs and
	// 3-12° for the worst 5 %, depending on the site; over 0.7-1.8 m of height ~5°
	for (const char *name : {"cafe", "office", "large"}) {
		const Scenario sc = load_scenario(find_scenario(name));
		std::vector<FieldVariation> v;
		for (std::uint64_t seed = 1; seed <= 4; seed++) {
			World w(sc, seed);
			v.push_back(field_variation(w.site(), w.field(), 1.3, seed, 1500));
		}
		const FieldVariation p = FieldVariation::pool(v);
		const double p50 = p.at(0.3, false), p95 = p.at(0.3, true);
		if (!(p50 <= 3.0 && p95 >= 3.0 && p95 <= 12.0 && p.z_p50_deg <= 5.0)) {
			fail_msg("%s: 30 cm p50 %.2f°, p95 %.2f°, z p50 %.2f°", name, p50, p95,
				 p.z_p50_deg);
		}
		// the field direction changes more with distance (Fig. 7b)
		assert_true(p.at(3.0, false) > p50 && p.at(12.0, false) > p.at(1.0, false));
	}
}

static void test_moved_chairs_change_the_field_near_them_only(void **)
{
	const Scenario sc = load_scenario(find_scenario("cafe"));
	World w(sc, 4);
	const MagneticField before = w.field();
	w.rearrange(1);
	// a source of the movable group moved ...
	std::size_t moved = 0;
	for (std::size_t i = 0; i < before.dipoles().size(); i++) {
		const Dipole &a = before.dipoles()[i], &b = w.field().dipoles()[i];
		if (a.group == 1) {
			moved += std::hypot(a.x - b.x, a.y - b.y) > 1e-9;
			assert_true(std::hypot(a.x - b.x, a.y - b.y) <= 0.8 + 1e-9);
		} else {
			assert_true(a.x == b.x && a.y == b.y);
		}
	}
	assert_true(moved > 0);
	// ... and along the aisles the direction changes by a few degrees at most for most
	// places (paper Fig. 8: temporal std < 4° indoors)
	std::vector<double> d;
	for (const auto &p : w.site().points()) {
		d.push_back(angle_diff(before.direction(p.x, p.y, 1.3),
				       w.field().direction(p.x, p.y, 1.3)) /
			    kDeg);
	}
	assert_true(percentile(d, 0.5) < 4.0);
}

static void test_measurement_ranges_are_biased_by_the_hardware_and_obstructions(void **)
{
	const Scenario sc = load_scenario(find_scenario("office"));
	World w(sc, 1);
	const Trajectory t = w.walk(0, 120);
	const auto r = w.ranges(0, t, 0, 120);
	std::vector<double> los, nlos;
	for (const auto &x : r) {
		if (x.range_m < 0 || x.range_m > 30) {
			continue; // garbage, as the recordings have
		}
		(x.nlos ? nlos : los).push_back(x.range_m - x.true_m);
	}
	assert_true(los.size() > 50 && nlos.size() > 50);
	// LOS: the antenna-delay bias and the fitted DS-TWR noise; NLOS: a positive excess
	expect_near(percentile(los, 0.5), sc.uwb.bias_m, 0.03);
	assert_true(percentile(nlos, 0.5) > percentile(los, 0.5) + 0.05);
	assert_true(percentile(nlos, 0.05) > sc.uwb.bias_m - 0.15);
	// about the scenario's exchange rate, round robin over all beacons
	const double rate = static_cast<double>(r.size()) / 120.0;
	assert_true(rate > 0.6 * sc.uwb.rate_hz && rate <= 1.1 * sc.uwb.rate_hz);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_dipole_field_on_axis_and_equator_follows_jackson),
		cmocka_unit_test(test_long_rod_field_is_the_two_dimensional_line_dipole),
		cmocka_unit_test(test_finite_rod_field_equals_the_sum_of_its_dipoles),
		cmocka_unit_test(test_earth_field_has_its_strength_inclination_and_north),
		cmocka_unit_test(test_walls_make_links_nlos_only_below_their_top),
		cmocka_unit_test(test_scenario_errors_name_file_line_and_keyword),
		cmocka_unit_test(test_every_shipped_scenario_loads_and_walks),
		cmocka_unit_test(test_walkers_keep_pace_stop_at_points_and_hold_the_phone_up),
		cmocka_unit_test(test_vio_reads_098_of_distance_with_005_spread),
		cmocka_unit_test(test_vio_frame_maps_to_the_building_by_the_true_theta_and_scale),
		cmocka_unit_test(test_vio_heading_drift_grows_as_the_square_root_of_time),
		cmocka_unit_test(test_vio_restart_starts_a_new_frame_at_the_phone),
		cmocka_unit_test(test_magnetometer_rotated_by_vio_gives_the_field_direction),
		cmocka_unit_test(test_shipped_fields_match_the_papers_figure_7),
		cmocka_unit_test(test_moved_chairs_change_the_field_near_them_only),
		cmocka_unit_test(
			test_measurement_ranges_are_biased_by_the_hardware_and_obstructions),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
