// SPDX-License-Identifier: BSD-3-Clause
#include "scenario.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <sys/stat.h>

#ifndef LODESTONE_SCENARIO_SRC_DIR
#define LODESTONE_SCENARIO_SRC_DIR ""
#endif
#ifndef LODESTONE_SCENARIO_DATA_DIR
#define LODESTONE_SCENARIO_DATA_DIR ""
#endif

namespace lodestone::world
{

namespace
{

struct Line {
	const std::string &file;
	int no;
	std::vector<std::string> tok;

	[[noreturn]] void fail(const std::string &what) const
	{
		throw ScenarioError(file + ":" + std::to_string(no) + ": " + tok[0] + ": " + what);
	}
	double num(std::size_t i) const
	{
		if (i >= tok.size()) {
			fail("expected a number after '" + tok[i - 1] + "'");
		}
		char *end = nullptr;
		errno = 0;
		const double v = std::strtod(tok[i].c_str(), &end);
		if (tok[i].empty() || *end != '\0' || errno == ERANGE || !std::isfinite(v)) {
			fail("expected a number, got '" + tok[i] + "'");
		}
		return v;
	}
};

// Options after the positional numbers: "name v" or "name v1 v2", each at most once.
struct Options {
	struct Opt {
		int arity;
		double *a, *b;
		bool seen = false;
	};
	std::map<std::string, Opt> opts;

	Options &one(const char *n, double *a)
	{
		opts.emplace(n, Opt{1, a, nullptr});
		return *this;
	}
	Options &two(const char *n, double *a, double *b)
	{
		opts.emplace(n, Opt{2, a, b});
		return *this;
	}
	void parse(const Line &l, std::size_t from)
	{
		for (std::size_t i = from; i < l.tok.size();) {
			auto it = opts.find(l.tok[i]);
			if (it == opts.end()) {
				std::string all;
				for (const auto &[k, o] : opts) {
					all += (all.empty() ? "" : ", ") + k;
				}
				l.fail("unknown option '" + l.tok[i] +
				       "' (known: " + (all.empty() ? "none" : all) + ")");
			}
			if (it->second.seen) {
				l.fail("option '" + l.tok[i] + "' given twice");
			}
			it->second.seen = true;
			*it->second.a = l.num(i + 1);
			if (it->second.arity == 2) {
				*it->second.b = l.num(i + 2);
			}
			i += 1 + static_cast<std::size_t>(it->second.arity);
		}
	}
};

std::vector<std::string> tokenize(const std::string &s)
{
	std::vector<std::string> t;
	std::istringstream in(s);
	std::string w;
	while (in >> w) {
		t.push_back(w);
	}
	return t;
}

bool is_file(const std::string &p)
{
	struct stat st {
	};
	return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

} // namespace

Scenario parse_scenario(const std::string &text, const std::string &file)
{
	Scenario sc;
	sc.file = file;
	std::istringstream in(text);
	std::string raw;
	int no = 0;
	bool header = false, have_floor = false;
	while (std::getline(in, raw)) {
		no++;
		const auto hash = raw.find('#');
		const std::string body = hash == std::string::npos ? raw : raw.substr(0, hash);
		Line l{file, no, tokenize(body)};
		if (l.tok.empty()) {
			continue;
		}
		const std::string &k = l.tok[0];
		if (!header) {
			if (k != "lodestone-scenario" || l.tok.size() != 2 || l.tok[1] != "1") {
				throw ScenarioError(file + ":" + std::to_string(no) +
						    ": expected the header 'lodestone-scenario 1'");
			}
			header = true;
			continue;
		}
		auto need = [&](std::size_t n) {
			if (l.tok.size() < n + 1) {
				l.fail("expected " + std::to_string(n) + " values");
			}
		};
		if (k == "name") {
			need(1);
			sc.name = l.tok[1];
		} else if (k == "about") {
			const auto p = body.find("about");
			std::string a = body.substr(p + 5);
			a.erase(0, a.find_first_not_of(" \t"));
			a.erase(a.find_last_not_of(" \t\r") + 1);
			sc.about += (sc.about.empty() ? "" : " ") + a;
		} else if (k == "floor") {
			need(4);
			sc.x0 = l.num(1), sc.y0 = l.num(2), sc.x1 = l.num(3), sc.y1 = l.num(4);
			if (!(sc.x1 > sc.x0 && sc.y1 > sc.y0)) {
				l.fail("expected x0 y0 x1 y1 with x1 > x0 and y1 > y0");
			}
			have_floor = true;
		} else if (k == "ceiling") {
			need(1);
			sc.ceiling_m = l.num(1);
		} else if (k == "beacon") {
			need(4);
			const double id = l.num(1);
			if (id < 0 || id > 65535 || id != std::floor(id)) {
				l.fail("beacon id must be an integer in [0, 65535]");
			}
			for (const auto &b : sc.beacons) {
				if (b.id == static_cast<std::uint32_t>(id)) {
					l.fail("beacon id " + l.tok[1] + " given twice");
				}
			}
			sc.beacons.push_back(
				{static_cast<std::uint32_t>(id), l.num(2), l.num(3), l.num(4)});
			Options().parse(l, 5);
		} else if (k == "wall") {
			need(4);
			Wall w{l.num(1), l.num(2), l.num(3), l.num(4), sc.ceiling_m, 0.35, 8.0};
			Options()
				.one("height", &w.height_m)
				.one("nlos", &w.nlos_mean_m)
				.one("loss", &w.loss_db)
				.parse(l, 5);
			sc.walls.push_back(w);
		} else if (k == "block") {
			// "block X0 Y0 X1 Y1 ...": a room, four walls with the same options
			need(4);
			const double ax = l.num(1), ay = l.num(2), bx = l.num(3), by = l.num(4);
			Wall w{0, 0, 0, 0, sc.ceiling_m, 0.35, 8.0};
			Options()
				.one("height", &w.height_m)
				.one("nlos", &w.nlos_mean_m)
				.one("loss", &w.loss_db)
				.parse(l, 5);
			const double c[5][2] = {{ax, ay}, {bx, ay}, {bx, by}, {ax, by}, {ax, ay}};
			for (int i = 0; i < 4; i++) {
				w.x0 = c[i][0], w.y0 = c[i][1], w.x1 = c[i + 1][0],
				w.y1 = c[i + 1][1];
				sc.walls.push_back(w);
			}
		} else if (k == "pillar") {
			need(3);
			Pillar p{l.num(1), l.num(2), l.num(3), 0.5, 10.0};
			Options().one("nlos", &p.nlos_mean_m).one("loss", &p.loss_db).parse(l, 4);
			sc.pillars.push_back(p);
		} else if (k == "point") {
			need(2);
			sc.points.push_back({l.num(1), l.num(2)});
			Options().parse(l, 3);
		} else if (k == "points") {
			// "points grid DX DY [margin M]": a grid of test points over the floor, minus
			// those too close to a wall or pillar (dropped in World).
			need(3);
			if (l.tok[1] == "line") {
				// "points line X0 Y0 X1 Y1 STEP": evenly along an aisle, both ends included
				need(6);
				const double ax = l.num(2), ay = l.num(3), bx = l.num(4),
					     by = l.num(5);
				const double step = l.num(6);
				const double len = std::hypot(bx - ax, by - ay);
				if (!(step > 0.2)) {
					l.fail("expected a step above 0.2 m");
				}
				const int n =
					std::max(1, static_cast<int>(std::lround(len / step)));
				for (int i = 0; i <= n; i++) {
					const double u = static_cast<double>(i) / n;
					Point2 p{ax + u * (bx - ax), ay + u * (by - ay)};
					bool dup = false;
					for (const auto &q : sc.points) {
						dup = dup ||
						      std::hypot(q.x - p.x, q.y - p.y) < 0.05;
					}
					if (!dup) {
						sc.points.push_back(p);
					}
				}
				Options().parse(l, 7);
				continue;
			}
			if (l.tok[1] != "grid") {
				l.fail("expected 'points grid DX DY' or 'points line X0 Y0 X1 Y1 "
				       "STEP'");
			}
			const double dx = l.num(2), dy = l.num(3);
			double margin = 1.0;
			Options().one("margin", &margin).parse(l, 4);
			if (!(dx > 0.2 && dy > 0.2) || !have_floor) {
				l.fail("needs a floor line before it and spacings above 0.2 m");
			}
			// integer counters: the same points however the spacing rounds
			const int ny = static_cast<int>(
				std::floor((sc.y1 - sc.y0 - 2 * margin) / dy + 1e-9));
			const int nx = static_cast<int>(
				std::floor((sc.x1 - sc.x0 - 2 * margin) / dx + 1e-9));
			for (int j = 0; j <= ny; j++) {
				for (int i = 0; i <= nx; i++) {
					sc.points.push_back(
						{sc.x0 + margin + i * dx, sc.y0 + margin + j * dy});
				}
			}
		} else if (k == "earth") {
			Options()
				.one("total_ut", &sc.earth.total_ut)
				.one("inclination_deg", &sc.earth.inclination_deg)
				.one("north_deg", &sc.earth.north_deg)
				.parse(l, 1);
		} else if (k == "dipole") {
			need(6);
			Dipole d{l.num(1), l.num(2), l.num(3), l.num(4), l.num(5), l.num(6), 0};
			double g = 0;
			Options().one("group", &g).parse(l, 7);
			d.group = static_cast<int>(g);
			sc.dipoles.push_back(d);
		} else if (k == "rod") {
			need(6);
			Rod r{l.num(1), l.num(2), l.num(3), l.num(4), l.num(5), l.num(6), 0.15, 0};
			double g = 0;
			Options().one("radius", &r.radius_m).one("group", &g).parse(l, 7);
			r.group = static_cast<int>(g);
			if (!(r.z1 > r.z0) || !(r.radius_m > 0)) {
				l.fail("expected z1 > z0 and a positive radius");
			}
			sc.rods.push_back(r);
		} else if (k == "random") {
			need(1);
			RandomSources rs{};
			if (l.tok[1] == "rods") {
				rs.kind = RandomSources::rods;
			} else if (l.tok[1] == "dipoles") {
				rs.kind = RandomSources::dipoles;
			} else {
				l.fail("expected 'rods' or 'dipoles', got '" + l.tok[1] + "'");
			}
			double count = -1, g = 0;
			rs.strength_min = rs.strength_max = -1;
			rs.z0 = 0, rs.z1 = sc.ceiling_m, rs.margin_m = 0, rs.clear_m = 0;
			Options()
				.one("count", &count)
				.two("strength", &rs.strength_min, &rs.strength_max)
				.two("z", &rs.z0, &rs.z1)
				.one("margin", &rs.margin_m)
				.one("clear", &rs.clear_m)
				.one("group", &g)
				.parse(l, 2);
			if (count < 0 || count > 100000 || rs.strength_min < 0 ||
			    rs.strength_max < rs.strength_min || !(rs.z1 >= rs.z0)) {
				l.fail("needs count N, strength MIN MAX (0 <= MIN <= MAX) and z Z0 "
				       "Z1");
			}
			rs.count = static_cast<int>(count);
			rs.group = static_cast<int>(g);
			sc.random.push_back(rs);
		} else if (k == "movable") {
			// "movable GROUP MAX_M [turn DEG]": that group moves between visits
			need(2);
			Movable mv{static_cast<int>(l.num(1)), l.num(2), 45};
			Options().one("turn", &mv.turn_deg).parse(l, 3);
			sc.movable.push_back(mv);
		} else if (k == "walkers") {
			WalkerParams &w = sc.walkers;
			double mapping = w.mapping;
			Options()
				.two("speed_kmh", &w.speed_kmh_min, &w.speed_kmh_max)
				.two("stop_s", &w.stop_s_min, &w.stop_s_max)
				.two("height_m", &w.height_m_min, &w.height_m_max)
				.one("max_leg_m", &w.max_leg_m)
				.one("mapping", &mapping)
				.one("mapping_s", &w.mapping_s)
				.one("test_s", &w.test_s)
				.one("skip_s", &w.skip_s)
				.one("look_deg", &w.look_deg)
				.one("camera_down_deg", &w.camera_down_deg)
				.parse(l, 1);
			if (mapping < 0 || mapping > 16) {
				l.fail("mapping: expected 0..16 walkers");
			}
			w.mapping = static_cast<int>(mapping);
		} else if (k == "vio") {
			VioParams &v = sc.vio;
			Options()
				.one("rate_hz", &v.rate_hz)
				.two("scale", &v.scale_mean, &v.scale_sigma)
				.one("drift_deg_sqrt_s", &v.drift_deg_sqrt_s)
				.one("turn_error", &v.turn_error)
				.one("jumps_per_min", &v.jumps_per_min)
				.two("jump_m", &v.jump_m_min, &v.jump_m_max)
				.one("jitter_m", &v.jitter_m)
				.one("attitude_deg", &v.attitude_deg)
				.one("start_limited_s", &v.start_limited_s)
				.one("restarts_per_min", &v.restarts_per_min)
				.parse(l, 1);
			// Poisson rates of zero or more (a negative one would fire at every sample)
			if (!(v.jumps_per_min >= 0) || !(v.restarts_per_min >= 0) ||
			    !(v.start_limited_s >= 0)) {
				l.fail("jumps_per_min, restarts_per_min and start_limited_s must "
				       "be 0 "
				       "or more");
			}
		} else if (k == "mag") {
			MagParams &m = sc.mag;
			Options()
				.one("rate_hz", &m.rate_hz)
				.one("noise_ut", &m.noise_ut)
				.two("hard_iron_ut", &m.hard_iron_ut_min, &m.hard_iron_ut_max)
				.one("soft_iron", &m.soft_iron)
				.parse(l, 1);
		} else if (k == "uwb") {
			UwbParams &u = sc.uwb;
			Options()
				.one("rate_hz", &u.rate_hz)
				.one("bias_m", &u.bias_m)
				.one("body_nlos_m", &u.body_nlos_mean_m)
				.one("body_loss_db", &u.body_loss_db)
				.one("body_angle_deg", &u.body_angle_deg)
				.one("garbage_prob", &u.garbage_prob)
				.parse(l, 1);
		} else if (k == "gateway") {
			// the deployment's lodestoned configuration (KEY VALUE): checked by whoever
			// applies it (lodestone eval, lodestone demo)
			need(2);
			if (l.tok.size() != 3) {
				l.fail("expected 'gateway KEY VALUE'");
			}
			sc.gateway.emplace_back(l.tok[1], l.tok[2]);
		} else if (k == "fault") {
			need(1);
			if (l.tok[1] == "idle") {
				sc.idle = true;
				Options().parse(l, 2);
			} else if (l.tok[1] == "mag_rotation_deg") {
				sc.mag_rotation_deg = l.num(2);
				Options().parse(l, 3);
			} else {
				l.fail("expected 'idle' or 'mag_rotation_deg X'");
			}
		} else {
			l.fail("unknown keyword");
		}
	}
	if (!header) {
		throw ScenarioError(file + ": empty (expected the header 'lodestone-scenario 1')");
	}
	if (sc.name.empty() || !have_floor || sc.beacons.empty() || sc.points.size() < 2) {
		throw ScenarioError(file + ": a scenario needs name, floor, at least one beacon "
					   "and two test points");
	}
	const double rates[] = {sc.vio.rate_hz, sc.mag.rate_hz, sc.uwb.rate_hz};
	for (double r : rates) {
		if (!(r > 0.1 && r <= 1000)) {
			throw ScenarioError(file + ": sensor rates must lie in (0.1, 1000] Hz");
		}
	}
	return sc;
}

Scenario load_scenario(const std::string &path)
{
	std::ifstream f(path);
	if (!f) {
		throw ScenarioError(path + ": cannot read");
	}
	std::stringstream ss;
	ss << f.rdbuf();
	return parse_scenario(ss.str(), path);
}

std::vector<std::string> scenario_names()
{
	return {"cafe", "office", "large", "room", "room-badmag", "room-rearranged", "idle"};
}

std::string find_scenario(const std::string &name)
{
	if (name.find('/') != std::string::npos ||
	    (name.size() > 4 && name.compare(name.size() - 4, 4, ".scn") == 0)) {
		if (!is_file(name)) {
			throw ScenarioError(name + ": no such scenario file");
		}
		return name;
	}
	std::vector<std::string> dirs;
	if (const char *e = std::getenv("LODESTONE_SCENARIOS"); e && *e) {
		dirs.emplace_back(e);
	}
	dirs.emplace_back(LODESTONE_SCENARIO_SRC_DIR);
	dirs.emplace_back(LODESTONE_SCENARIO_DATA_DIR);
	for (const auto &d : dirs) {
		std::string path = d;
		path += "/";
		path += name;
		path += ".scn";
		if (!d.empty() && is_file(path)) {
			return path;
		}
	}
	std::string all;
	for (const auto &n : scenario_names()) {
		all += (all.empty() ? "" : ", ") + n;
	}
	throw ScenarioError("unknown scenario '" + name + "' (known: " + all + ")");
}

} // namespace lodestone::world
