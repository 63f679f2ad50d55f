// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone demo [--out DIR] [--speed X] [--seed S] [--map-s T] [--reloc-s T] [--no-report]
//                [--quick] [--quiet]
// The whole system in simulation, in two acts, on a live one-screen status:
//   1. the cafe's five beacons and three walkers' tags run the real firmware on simulated
//      DW1000s (the world model's radio level); two phones walk the cafe and their sessions
//      build the magnetic map as they converge;
//   2. a third phone starts its app afresh and relocalizes from that map.
// Then the evaluation report (`lodestone eval` on the cafe) is written to DIR, with the demo's
// own summary, and the paths are printed. Virtual time runs --speed times real time. --quick:
// short walks, a one-seed short report, no pacing (tests).
//
// The sessions run in this process, on the estimator core lodestoned's sessions run
// (core/estimator.hpp) and a crowd map like the daemon's; with the service (lodestoned, the
// phone client) on main, the same three phone streams go to a lodestoned on localhost instead
// (see README: what is left).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <sys/stat.h>
#include <thread>
#include <unistd.h>

#include "cli/common.hpp"
#include "core/magmap.hpp"
#include "eval/eval.hpp"
#include "io/error.hpp"
#include "radio.hpp"
#include "stream.hpp"

namespace lodestone::cli
{

namespace
{

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

double wall_now()
{
	return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
		.count();
}

struct Phone {
	std::string name;
	int walker;
	double t_start, t_end;
	world::PhoneSession session;
	std::unique_ptr<world::PhoneStream> stream;
	std::unique_ptr<Estimator> est;
	world::PhoneEvent ev{};
	bool has_ev = false, started = false;
	std::uint64_t ranges = 0, observations = 0;
	double pos_err = NAN, head_err = NAN;
	PoseStatus status = PoseStatus::initializing;
	double fix_s = -1, fix_from = -1, acquire_err = NAN;
	std::vector<double> errs;
};

void status_screen(FILE *f, bool tty, double t, double speed, int act, const world::Scenario &sc,
		   const std::vector<Phone> &phones, const MagMap &map, std::uint64_t radio_ranges,
		   double nlos_share)
{
	if (tty) {
		std::fprintf(f, "\033[H\033[2J");
	}
	std::fprintf(f, "Lodestone demo: %s (%.0f m², %zu beacons) — t = %5.1f s virtual (x%.0f)\n",
		     sc.name.c_str(), sc.area_m2(), sc.beacons.size(), t, speed);
	std::fprintf(f, "%s\n\n",
		     act == 1 ? "act 1/2: two phones walk the cafe and build the magnetic map"
			      : "act 2/2: a fresh phone starts its app and relocalizes from the map");
	std::fprintf(f, "radio   %zu beacons and %zu tags run the firmware on simulated DW1000s: "
			"%llu ranges, %.0f%% NLOS\n",
		     sc.beacons.size(), phones.size(), static_cast<unsigned long long>(radio_ranges),
		     100 * nlos_share);
	std::fprintf(f, "map     %zu cells of 30 cm, %.0f observations\n\n", map.cells(),
		     map.total_weight());
	std::fprintf(f, "%-9s %-13s %12s %12s %8s   %s\n", "device", "state", "position err",
		     "heading err", "ranges", "");
	for (const auto &p : phones) {
		if (!p.started) {
			std::fprintf(f, "%-9s %-13s %12s %12s %8s   app starts at %.0f s\n",
				     p.name.c_str(), "-", "-", "-", "-", p.t_start);
			continue;
		}
		char pe[32] = "-", he[32] = "-", note[64] = "";
		if (std::isfinite(p.pos_err)) {
			std::snprintf(pe, sizeof(pe), "%.2f m", p.pos_err);
			std::snprintf(he, sizeof(he), "%.1f°", p.head_err);
		}
		if (p.fix_s >= 0) {
			std::snprintf(note, sizeof(note), "fix %.1f s after start", p.fix_s);
		} else if (p.t_start > 0) {
			std::snprintf(note, sizeof(note), "no fix yet");
		}
		std::fprintf(f, "%-9s %-13s %12s %12s %8llu   %s\n", p.name.c_str(),
			     pose_status_name(p.status), pe, he,
			     static_cast<unsigned long long>(p.ranges), note);
	}
	std::fflush(f);
}

} // namespace

int cmd_demo(int argc, char **argv)
{
	const Args a("lodestone demo", argc, argv, 2,
		     {{"out", true},
		      {"speed", true},
		      {"seed", true},
		      {"map-s", true},
		      {"reloc-s", true},
		      {"no-report", false},
		      {"quick", false},
		      {"quiet", false}});
	const bool quick = a.has("quick");
	const std::string out = a.get("out", "build/demo");
	const double speed = a.number("speed", quick ? 10000 : 4);
	const std::uint64_t seed = static_cast<std::uint64_t>(a.integer("seed", 1, 0, 1ll << 40));
	const double map_s = a.number("map-s", quick ? 40 : 100);
	const double reloc_s = a.number("reloc-s", quick ? 10 : 30);
	if (!(speed > 0 && speed <= 10000) || !(map_s >= 10 && map_s <= 3600) ||
	    !(reloc_s >= 5 && reloc_s <= 600)) {
		throw UsageError("lodestone demo: --speed in (0, 10000], --map-s in [10, 3600], "
				 "--reloc-s in [5, 600]");
	}
	const bool quiet = a.has("quiet"), tty = isatty(1) != 0;
	::mkdir(out.c_str(), 0755);

	const world::Scenario sc = world::load_scenario(world::find_scenario("cafe"));
	world::World w(sc, seed);
	const double t_end = map_s + reloc_s;
	// two mappers surveying the floor, then the walker whose phone starts afresh
	std::vector<world::Trajectory> walks = {w.walk(0, map_s, true), w.walk(1, map_s, true),
						w.walk(2, t_end)};
	if (!quiet) {
		std::printf("radio: running the firmware of %zu beacons and 3 tags on simulated "
			    "DW1000s for %.0f s of virtual time...\n",
			    sc.beacons.size(), t_end);
	}
	const auto ranges = world::radio_ranges(w, {&walks[0], &walks[1], &walks[2]}, t_end, seed);
	std::uint64_t n_ranges = 0, n_nlos = 0;
	for (const auto &v : ranges) {
		n_ranges += v.size();
		for (const auto &r : v) {
			n_nlos += r.nlos;
		}
	}
	std::vector<BeaconPos> beacons;
	for (const auto &b : sc.beacons) {
		beacons.push_back({b.id, b.x, b.y, b.z});
	}
	MagMap map;
	std::vector<Phone> phones(3);
	for (int k = 0; k < 3; k++) {
		Phone &p = phones[static_cast<std::size_t>(k)];
		p.name = "phone-" + std::to_string(k + 1);
		p.walker = k;
		p.t_start = k < 2 ? 0 : map_s;
		p.t_end = k < 2 ? map_s : t_end;
		p.session = w.session(k, walks[static_cast<std::size_t>(k)], p.t_start, p.t_end,
				      k < 2 ? 0 : 1);
		p.stream = std::make_unique<world::PhoneStream>(
			p.session, ranges[static_cast<std::size_t>(k)], p.t_start, p.t_end, 0.02);
		EstimatorConfig cfg;
		cfg.range_bias_m = sc.uwb.bias_m;
		cfg.seed = seed * 10 + static_cast<std::uint64_t>(k);
		p.est = std::make_unique<Estimator>(cfg, beacons, k < 2 ? nullptr : &map);
		p.has_ev = p.stream->next(p.ev);
	}

	const double w0 = wall_now();
	double next_screen = 0, next_take = 0.5;
	std::uint64_t radio_seen = 0, nlos_seen = 0;
	for (;;) {
		// the phone whose next event is first
		Phone *p = nullptr;
		for (auto &q : phones) {
			if (q.has_ev && (!p || q.ev.send_t < p->ev.send_t)) {
				p = &q;
			}
		}
		const double t = p ? p->ev.send_t : t_end;
		// pace: virtual time runs speed x real time
		const double due = w0 + t / speed;
		while (wall_now() < due || t >= next_screen) {
			if (t >= next_screen) {
				if (!quiet && (tty || std::fmod(next_screen, 10.0) < 0.2)) {
					status_screen(stdout, tty, std::fmin(t, t_end), speed,
						      t < map_s ? 1 : 2, sc, phones, map, radio_seen,
						      radio_seen ? static_cast<double>(nlos_seen) /
									   static_cast<double>(radio_seen)
								 : 0.0);
				}
				next_screen += 0.2;
				continue;
			}
			std::this_thread::sleep_for(std::chrono::milliseconds(
				static_cast<int>(std::fmin(50.0, (due - wall_now()) * 1000) + 1)));
		}
		if (!p) {
			break;
		}
		// the mappers' converged observations join the crowd map twice a second
		if (t >= next_take) {
			for (auto &q : phones) {
				if (q.walker < 2) {
					for (auto o : q.est->take_contributions()) {
						o.session = static_cast<std::uint32_t>(q.walker + 1);
						map.add(o);
						q.observations++;
					}
				}
			}
			next_take += 0.5;
		}
		p->started = true;
		const world::PhoneSession &ps = p->session;
		switch (p->ev.kind) {
		case world::PhoneEvent::mag: {
			const auto &m = ps.mag[p->ev.index];
			p->est->on_mag({m.t, m.bx, m.by, m.bz, true});
			break;
		}
		case world::PhoneEvent::range: {
			const auto &r = p->stream->range(p->ev);
			RangeInput in;
			in.t = r.t, in.beacon = r.beacon, in.range_m = r.range_m, in.nlos = r.nlos_hint;
			in.seq = r.seq;
			p->est->on_range(in);
			p->ranges++;
			radio_seen++;
			nlos_seen += r.nlos;
			break;
		}
		case world::PhoneEvent::vio: {
			const auto &v = ps.vio[p->ev.index];
			VioInput in;
			in.t = v.t, in.px = v.px, in.py = v.py, in.pz = v.pz;
			in.qw = v.qw, in.qx = v.qx, in.qy = v.qy, in.qz = v.qz;
			in.tracking = v.limited ? Tracking::limited : Tracking::normal;
			p->est->on_vio(in);
			p->status = p->est->status();
			if (p->status != PoseStatus::initializing) {
				const PoseOutput po = p->est->pose();
				const auto &tr = ps.truth[p->ev.index];
				p->pos_err = std::sqrt((po.x - tr.x) * (po.x - tr.x) +
						       (po.y - tr.y) * (po.y - tr.y) +
						       (po.z - tr.z) * (po.z - tr.z));
				p->head_err = std::fabs(std::remainder(po.theta - tr.theta, 2 * kPi)) /
					      kDeg;
				p->errs.push_back(p->pos_err);
				if (p->walker == 2) {
					if (std::isnan(p->acquire_err) && tr.t >= p->t_start + 1.0) {
						p->acquire_err = p->head_err;
					}
					if (p->fix_s < 0 && p->pos_err < 0.5 && p->head_err < 10) {
						p->fix_from = p->fix_from < 0 ? tr.t : p->fix_from;
						if (tr.t - p->fix_from >= 0.5) {
							p->fix_s = p->fix_from - p->t_start;
						}
					} else if (p->fix_s < 0) {
						p->fix_from = -1;
					}
				}
			}
			break;
		}
		}
		p->has_ev = p->stream->next(p->ev);
	}
	if (!quiet) {
		status_screen(stdout, tty, t_end, speed, 2, sc, phones, map, radio_seen,
			      radio_seen ? static_cast<double>(nlos_seen) /
						   static_cast<double>(radio_seen)
					 : 0.0);
	}

	// the demo's own summary
	const std::string demo_json = out + "/demo.json";
	FILE *f = std::fopen(demo_json.c_str(), "w");
	if (!f) {
		throw io::InputError(demo_json, 0, "cannot create");
	}
	std::fprintf(f, "{\n  \"scenario\": \"cafe\", \"seed\": %llu, \"fidelity\": \"radio\",\n",
		     static_cast<unsigned long long>(seed));
	std::fprintf(f, "  \"ranges\": %llu, \"map_cells\": %zu, \"devices\": [\n",
		     static_cast<unsigned long long>(n_ranges), map.cells());
	for (std::size_t i = 0; i < phones.size(); i++) {
		const Phone &p = phones[i];
		std::fprintf(f,
			     "    {\"device\": \"%s\", \"status\": \"%s\", \"location_p80_m\": %.3f, "
			     "\"heading_err_deg\": %.2f, \"ranges\": %llu",
			     p.name.c_str(), pose_status_name(p.status),
			     p.errs.empty() ? -1.0 : world::percentile(p.errs, 0.8), p.head_err,
			     static_cast<unsigned long long>(p.ranges));
		if (p.walker == 2) {
			std::fprintf(f, ", \"acquisition_err_deg\": %.2f, \"time_to_fix_s\": %.2f",
				     p.acquire_err, p.fix_s);
		}
		std::fprintf(f, "}%s\n", i + 1 < phones.size() ? "," : "");
	}
	std::fprintf(f, "  ]\n}\n");
	std::fclose(f);
	if (!quiet) {
		const Phone &p3 = phones[2];
		std::printf("\nphone-3 relocalized: heading %.1f° off a second after its start, ",
			    p3.acquire_err);
		if (p3.fix_s >= 0) {
			std::printf("fix (0.5 m, 10°) %.1f s after its start\n", p3.fix_s);
		} else {
			std::printf("no fix within %.0f s\n", reloc_s);
		}
	}
	if (a.has("no-report")) {
		std::printf("demo: %s\n", demo_json.c_str());
		return 0;
	}

	// the report: the paper's evaluation on the cafe (measurement level, two seeds)
	eval::Options o;
	o.scenarios = {"cafe"};
	o.seeds = quick ? 1 : 2;
	o.first_seed = seed;
	o.time_scale = quick ? 0.3 : 1.0;
	o.max_starts = quick ? 5 : 0;
	eval::Result r;
	{
		Progress prog(quick ? "report: lodestone eval --scenario cafe (quick)"
				    : "report: lodestone eval --scenario cafe --seeds 2");
		r = eval::run(o, [&](double x) { prog(x); });
	}
	const std::string json = out + "/eval.json", plots = out + "/plots";
	f = std::fopen(json.c_str(), "w");
	if (!f) {
		throw io::InputError(json, 0, "cannot create");
	}
	eval::write_json(r, o, f);
	std::fclose(f);
	::mkdir(plots.c_str(), 0755);
	f = std::fopen((plots + "/eval-data.json").c_str(), "w");
	if (!f) {
		throw io::InputError(plots + "/eval-data.json", 0, "cannot create");
	}
	eval::write_plot_data(r, f);
	std::fclose(f);
	const bool drawn = draw_plots(plots + "/eval-data.json", plots, true);
	if (!quiet) {
		eval::print_table(r, stdout);
	}
	std::printf("\nreport: %s (demo), %s (evaluation)%s%s\n", demo_json.c_str(), json.c_str(),
		    drawn ? ", plots in " : "", drawn ? (plots + "/").c_str() : "");
	std::printf("demo finished in %.0f s\n", wall_now() - w0);
	return drawn ? 0 : 1;
}

} // namespace lodestone::cli
