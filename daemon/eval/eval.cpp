// SPDX-License-Identifier: BSD-3-Clause
#include "eval/eval.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <memory>
#include <thread>

#include "core/config_keys.hpp"
#include "core/magmap.hpp"
#include "radio.hpp"
#include "stream.hpp"
#include "sim_sched.h"

namespace lodestone::eval
{

namespace
{

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr double kRelay_s = 0.020; // tag -> phone over BLE: ranges arrive after later VIO

double wall_now()
{
	return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
		.count();
}

double angle_err_deg(double a, double b)
{
	return std::fabs(std::remainder(a - b, 2 * kPi)) / kDeg;
}

// The estimator's inputs from the world's samples.
VioInput to_input(const world::VioSample &v)
{
	VioInput o;
	o.t = v.t;
	o.px = v.px, o.py = v.py, o.pz = v.pz;
	o.qw = v.qw, o.qx = v.qx, o.qy = v.qy, o.qz = v.qz;
	o.tracking = v.limited ? Tracking::limited : Tracking::normal;
	return o;
}
MagInput to_input(const world::MagSample &m)
{
	MagInput o;
	o.t = m.t;
	o.bx = m.bx, o.by = m.by, o.bz = m.bz;
	return o;
}
RangeInput to_input(const world::RangeSample &r)
{
	RangeInput o;
	o.t = r.t;
	o.beacon = r.beacon;
	o.range_m = r.range_m;
	o.nlos = r.nlos_hint;
	o.seq = r.seq;
	return o;
}

/**
 * Feed a session and the ranges within [t0, t1] to @p est in the order the phone sends them
 * (each range a BLE relay late);
 * after each VIO sample call @p on_vio(index of the sample, pose) once the estimator has
 * initialized.
 */
template <class F>
void feed(Estimator &est, const world::PhoneSession &ps,
	  const std::vector<world::RangeSample> &ranges, double t0, double t1, F &&on_vio)
{
	world::PhoneStream stream(ps, ranges, t0, t1, kRelay_s);
	for (world::PhoneEvent e; stream.next(e);) {
		switch (e.kind) {
		case world::PhoneEvent::mag:
			est.on_mag(to_input(ps.mag[e.index]));
			break;
		case world::PhoneEvent::range:
			est.on_range(to_input(stream.range(e)));
			break;
		case world::PhoneEvent::vio:
			est.on_vio(to_input(ps.vio[e.index]));
			if (est.status() != PoseStatus::initializing) {
				on_vio(e.index, est.pose());
			}
			break;
		}
	}
}

double pos_err(const PoseOutput &p, const world::SessionTruth &t)
{
	return std::sqrt((p.x - t.x) * (p.x - t.x) + (p.y - t.y) * (p.y - t.y) +
			 (p.z - t.z) * (p.z - t.z));
}

// The constant-field map (paper §V-C): every cell of @p m says the map's overall mean — "the
// entire map has the same field ... the mean of the field across the map".
MagMap constant_map(const MagMap &m)
{
	double c = 0, s = 0, n = 0;
	const auto cells = m.entries();
	for (const auto &e : cells) {
		c += e.cell.c, s += e.cell.s, n += e.cell.n;
	}
	MagMap out(m.params());
	if (n <= 0) {
		return out;
	}
	// Each cell keeps its own spread (a single sample's confidence), not the whole floor's:
	// the map claims the field is the same everywhere.
	const double mean = std::atan2(s, c);
	for (const auto &e : cells) {
		MagCell k = e.cell;
		const double r = std::sqrt(k.c * k.c + k.s * k.s);
		k.c = r * std::cos(mean);
		k.s = r * std::sin(mean);
		out.put(e.ix, e.iy, k);
	}
	return out;
}

std::vector<BeaconPos> beacons_of(const world::Scenario &sc)
{
	std::vector<BeaconPos> b;
	for (const auto &x : sc.beacons) {
		b.push_back({x.id, x.x, x.y, x.z});
	}
	return b;
}

} // namespace

const char *map_kind_name(int k)
{
	static const char *const n[] = {"grid30", "grid300", "constant"};
	return k >= 0 && k < kMapKinds ? n[k] : "?";
}

SeedResult run_one(const world::Scenario &sc, std::uint64_t seed, const Options &opt)
{
	const double w0 = wall_now();
	SeedResult res;
	res.seed = seed;
	world::World w(sc, seed);
	const auto &wp = sc.walkers;
	const int mappers = std::max(1, wp.mapping);
	const double map_s = wp.mapping_s * opt.time_scale, test_s = wp.test_s * opt.time_scale;
	const std::vector<BeaconPos> beacons = beacons_of(sc);
	EstimatorConfig cfg = opt.estimator;
	cfg.range_bias_m = sc.uwb.bias_m; // the site's calibration, not a tunable
	// the site's gateway configuration (its estimator keys), then the caller's overrides
	for (const auto *set : {&sc.gateway, &opt.estimator_set}) {
		for (const auto &[key, value] : *set) {
			const bool est = key.rfind("estimator.", 0) == 0;
			const std::string err =
				est ? set_estimator_config(cfg, key.substr(10), value) : "";
			if (!err.empty()) {
				std::string why = sc.file;
				why += ": gateway " + key;
				why += ": " + err;
				throw world::ScenarioError(why);
			}
		}
	}

	// walks: the mappers, then the walker whose stops are fresh starts
	std::vector<world::Trajectory> walks;
	walks.reserve(static_cast<std::size_t>(mappers) + 1);
	for (int k = 0; k < mappers; k++) {
		walks.emplace_back(w.walk(k, map_s, true));
	}
	walks.emplace_back(w.walk(mappers, test_s));
	std::vector<std::vector<world::RangeSample>> ranges;
	// The firmware lists at most TWR_MAX_BEACONS beacons per tag: a larger floor stays on the
	// measurement level even with --radio (the site's "ranges_from" says so).
	res.radio = opt.radio && static_cast<int>(sc.beacons.size()) <= world::radio_max_beacons();
	if (res.radio) {
		std::vector<const world::Trajectory *> tp;
		tp.reserve(walks.size());
		for (const auto &t : walks) {
			tp.push_back(&t);
		}
		ranges = world::radio_ranges(w, tp, std::max(map_s, test_s), seed);
	} else {
		for (int k = 0; k <= mappers; k++) {
			const auto &t = walks[static_cast<std::size_t>(k)];
			ranges.push_back(w.ranges(k, t, 0, t.duration()));
		}
	}
	for (const auto &rv : ranges) {
		res.ranges += rv.size();
		for (const auto &r : rv) {
			res.ranges_nlos += r.nlos;
		}
	}

	// 1. mapping sessions: location error and map observations
	MagMap::Params p30;
	MagMap::Params p300;
	p300.cell_m = 3.0;
	MagMap maps[kMapKinds] = {MagMap(p30), MagMap(p300), MagMap(p30)};
	for (int k = 0; k < mappers; k++) {
		const auto &walk = walks[static_cast<std::size_t>(k)];
		const world::PhoneSession ps = w.session(k, walk, 0, map_s, 0);
		res.vio_jumps += static_cast<std::uint64_t>(ps.jumps);
		EstimatorConfig c = cfg;
		c.seed = sim_seed_mix(seed, 100 + static_cast<std::uint64_t>(k));
		Estimator est(c, beacons, nullptr);
		// the pose nearest each stop's middle
		std::vector<double> stop_mid;
		for (const auto &st : walk.stops()) {
			if (st.t0 >= wp.skip_s && st.t1 - st.t0 >= 0.5) {
				stop_mid.push_back(0.5 * (st.t0 + st.t1));
			}
		}
		std::size_t next_stop = 0, next_restart = 0;
		double before_err = NAN; // at the last sample before the next restart
		res.vio_restarts += ps.restarts.size();
		feed(est, ps, ranges[static_cast<std::size_t>(k)], 0, map_s,
		     [&](std::size_t i, const PoseOutput &pose) {
			     const auto &tr = ps.truth[i];
			     if (next_restart < ps.restarts.size() &&
				 tr.t < ps.restarts[next_restart]) {
				     before_err = angle_err_deg(pose.theta, tr.theta);
			     }
			     // the heading a second after each AR session restart, in the new
			     // frame (restarts while the estimate still converges excepted)
			     while (next_restart < ps.restarts.size() &&
				    tr.t >= ps.restarts[next_restart] + opt.acquire_s) {
				     if (ps.restarts[next_restart] >= wp.skip_s) {
					     res.restart_heading_err_deg.push_back(
						     angle_err_deg(pose.theta, tr.theta));
					     res.restart_heading_before_deg.push_back(before_err);
				     }
				     next_restart++;
			     }
			     if (tr.t < wp.skip_s) {
				     return;
			     }
			     const double e = pos_err(pose, tr);
			     res.loc_err_all_m.push_back(e);
			     if (next_stop < stop_mid.size() && tr.t >= stop_mid[next_stop]) {
				     res.loc_err_m.push_back(e);
				     res.loc_err_2d_m.push_back(
					     std::hypot(pose.x - tr.x, pose.y - tr.y));
				     next_stop++;
			     }
		     });
		for (auto o : est.take_contributions()) {
			o.session = static_cast<std::uint32_t>(k + 1);
			maps[grid30].add(o);
			maps[grid300].add(o);
			res.observations++;
		}
	}
	maps[constant] = constant_map(maps[grid30]);
	for (const auto &e : maps[grid30].entries()) {
		double mean = 0, sigma = 0;
		if (e.cell.n >= maps[grid30].params().min_n &&
		    MagMap::cell_direction(e.cell, mean, sigma)) {
			const double c = maps[grid30].cell_m();
			res.cells.push_back({(e.ix + 0.5) * c, (e.iy + 0.5) * c, mean / kDeg,
					     sigma / kDeg, e.cell.n});
		}
	}

	// the field as the map was made (Fig. 7 is a survey of one moment)
	res.variation = world::field_variation(w.site(), w.field(), 1.3, seed, 2000);

	// 2. later: the chairs have moved (Fig. 8); fresh starts at the test walker's stops, once
	// per map kind
	w.rearrange(1);
	const auto &twalk = walks.back();
	const auto &tranges = ranges.back();
	std::uint64_t session = 1;
	for (const auto &st : twalk.stops()) {
		if (st.t0 < 1.0 || st.t0 + opt.window_s > test_s) {
			continue;
		}
		if (opt.max_starts > 0 && res.starts >= opt.max_starts) {
			break;
		}
		res.starts++;
		const double t0 = st.t0, t1 = st.t0 + opt.window_s;
		const world::TruthSample at0 = twalk.at(t0);
		const MagLookup here = maps[grid30].lookup(at0.x, at0.y);
		const bool on_map = here.ok && here.level <= 1;
		res.starts_on_map += on_map;
		// one AR session (the same VIO errors) served by each map
		const world::PhoneSession ps = w.session(mappers, twalk, t0, t1, session++);
		for (int kind = 0; kind < kMapKinds; kind++) {
			EstimatorConfig c = cfg;
			c.seed = sim_seed_mix(seed, 1000 + session * 4 +
							    static_cast<std::uint64_t>(kind));
			Estimator est(c, beacons, &maps[kind]);
			bool acquired = false;
			double fix_from = -1, fix = -1;
			feed(est, ps, tranges, t0, t1, [&](std::size_t i, const PoseOutput &pose) {
				const auto &tr = ps.truth[i];
				const double he = angle_err_deg(pose.theta, tr.theta);
				if (!acquired && tr.t >= t0 + opt.acquire_s) {
					res.heading_err_all_deg[kind].push_back(he);
					if (on_map) {
						res.heading_err_deg[kind].push_back(he);
					}
					acquired = true;
				}
				if (kind != grid30 || fix >= 0) {
					return;
				}
				if (pos_err(pose, tr) < opt.fix_pos_m && he < opt.fix_heading_deg) {
					if (fix_from < 0) {
						fix_from = tr.t;
					}
					if (tr.t - fix_from >= opt.fix_hold_s) {
						fix = fix_from - t0;
					}
				} else {
					fix_from = -1;
				}
			});
			if (!acquired) { // never initialized
				res.heading_err_all_deg[kind].push_back(180);
				if (on_map) {
					res.heading_err_deg[kind].push_back(180);
				}
			}
			if (kind == grid30) {
				if (fix < 0) {
					res.no_fix++;
					res.fix_s.push_back(opt.window_s);
				} else {
					res.fix_s.push_back(fix);
				}
			}
		}
	}
	res.wall_s = wall_now() - w0;
	return res;
}

Result run(const Options &opt, const std::function<void(double)> &progress)
{
	const double w0 = wall_now();
	Result r;
	r.radio = opt.radio;
	r.seeds = opt.seeds;
	for (const auto &name : opt.scenarios) {
		SiteResult s;
		s.scenario = world::load_scenario(world::find_scenario(name));
		s.name = s.scenario.name;
		s.about = s.scenario.about;
		s.area_m2 = s.scenario.area_m2();
		s.beacons = s.scenario.beacons.size();
		s.seeds.resize(static_cast<std::size_t>(opt.seeds));
		world::Site check(s.scenario); // a bad floor plan fails here, before any thread
		r.sites.push_back(std::move(s));
	}
	const std::size_t jobs = r.sites.size() * static_cast<std::size_t>(opt.seeds);
	std::atomic<std::size_t> next{0}, done{0};
	std::vector<std::string> errors(jobs);
	auto worker = [&]() {
		for (std::size_t j; (j = next.fetch_add(1)) < jobs;) {
			auto &site = r.sites[j / static_cast<std::size_t>(opt.seeds)];
			const std::uint64_t seed =
				opt.first_seed + j % static_cast<std::size_t>(opt.seeds);
			try {
				site.seeds[j % static_cast<std::size_t>(opt.seeds)] =
					run_one(site.scenario, seed, opt);
			} catch (const std::exception &e) {
				errors[j] = e.what();
			}
			done++;
		}
	};
	std::vector<std::thread> pool;
	const int n = std::max(1, std::min<int>(opt.threads, static_cast<int>(jobs)));
	pool.reserve(static_cast<std::size_t>(n));
	for (int i = 0; i < n; i++) {
		pool.emplace_back(worker);
	}
	while (done.load() < jobs) {
		if (progress) {
			progress(static_cast<double>(done.load()) / static_cast<double>(jobs));
		}
		std::this_thread::sleep_for(std::chrono::milliseconds(100));
	}
	for (auto &t : pool) {
		t.join();
	}
	for (const auto &e : errors) {
		if (!e.empty()) {
			throw std::runtime_error(e);
		}
	}
	if (progress) {
		progress(1.0);
	}
	for (auto &s : r.sites) {
		std::vector<world::FieldVariation> fv;
		for (const auto &x : s.seeds) {
			s.loc_err_m.insert(s.loc_err_m.end(), x.loc_err_m.begin(),
					   x.loc_err_m.end());
			s.loc_err_all_m.insert(s.loc_err_all_m.end(), x.loc_err_all_m.begin(),
					       x.loc_err_all_m.end());
			s.loc_err_2d_m.insert(s.loc_err_2d_m.end(), x.loc_err_2d_m.begin(),
					      x.loc_err_2d_m.end());
			for (int k = 0; k < kMapKinds; k++) {
				s.heading_err_deg[k].insert(s.heading_err_deg[k].end(),
							    x.heading_err_deg[k].begin(),
							    x.heading_err_deg[k].end());
				s.heading_err_all_deg[k].insert(s.heading_err_all_deg[k].end(),
								x.heading_err_all_deg[k].begin(),
								x.heading_err_all_deg[k].end());
			}
			s.fix_s.insert(s.fix_s.end(), x.fix_s.begin(), x.fix_s.end());
			s.restart_heading_err_deg.insert(s.restart_heading_err_deg.end(),
							 x.restart_heading_err_deg.begin(),
							 x.restart_heading_err_deg.end());
			s.restart_heading_before_deg.insert(s.restart_heading_before_deg.end(),
							    x.restart_heading_before_deg.begin(),
							    x.restart_heading_before_deg.end());
			for (const auto &c : x.cells) {
				s.map_std_deg.push_back(c.std_deg);
			}
			s.starts += x.starts;
			s.starts_on_map += x.starts_on_map;
			s.no_fix += x.no_fix;
			fv.push_back(x.variation);
		}
		s.variation = world::FieldVariation::pool(fv);
	}
	r.wall_s = wall_now() - w0;
	return r;
}

} // namespace lodestone::eval
