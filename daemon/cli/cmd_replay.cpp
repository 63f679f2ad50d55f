// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone replay --format slam3d --trace DIR [--exclude-beacon ID] [--map FILE]
//                  [--start-at T] [--particles N] [--seed S] [--scalar fixed|double]
//                  [--exact [--diag FILE]] --out FILE.csv
// Localize a recorded trace offline with the production estimator; one CSV row per VIO sample
// once initialized (columns in io/replay.hpp). Counters of skipped input go to stderr.
//
// By default the trace takes the production path: what a phone streaming it into lodestoned
// gives the daemon — every input through the wire messages (float positions, µs times, mm
// ranges; beacons in single precision as the store keeps them), the daemon's session logic
// (session/session_core.hpp: ranges put on the phone's clock, the same pose rule), and each
// pose through PoseEstimate. So `lodestone phone --format slam3d --trace DIR --out FILE.csv`
// against lodestoned (same seed and particles) writes the same file byte for byte.
// --exact: the trace's text values in double precision straight into the estimator instead
// (--diag FILE then writes its inner state per row). The particle filter's path depends on
// the last bit of its inputs, so the two differ row by row, not in accuracy. The messages'
// encoding is exact for every field, so the default skips the bytes themselves; --wire also
// encodes and decodes every message (the same rows, at the cost of the codec).
//
// lodestone replay --format lodestone (--trace FILE.lsr | --store FILE.db --session ID)
//                  [--map FILE] [--particles N] [--seed S] [--scalar ...] [--set K=V ...]
//                  [--exact] --out FILE.csv
// Play back a session recording (session/recording.hpp) through the same SessionCore the
// daemon ran: the same poses the daemon computed, one row per VIO input that was answered
// (through PoseEstimate as the phone got them; --exact: the estimator's own double output).
// From a store, the estimator settings the daemon used and the map versions the session saw
// come along; options given here override them.
#include <cstdio>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>

#include "io/error.hpp"

#include "cli/common.hpp"
#include "core/config_keys.hpp"
#include "io/magmap_file.hpp"
#include "io/replay.hpp"
#include "ls_frame.h"
#include "session/recording.hpp"
#include "session/session_core.hpp"
#include "session/wire.hpp"
#ifdef LODESTONE_HAVE_STORE
#include "store/store.hpp"
#endif

namespace lodestone::cli
{

namespace
{

void print_counters(const EstimatorCounters &c, std::size_t rows, double scale,
		    std::uint64_t unsorted, const pf::HeightModel &height)
{
	std::fprintf(stderr,
		     "replay: %zu rows; ranges %llu (applied %llu, gated %llu, garbage %llu, "
		     "unknown beacon %llu); vio jumps %llu, resets %llu (heading carried over "
		     "%llu); heading updates %llu; "
		     "resamples %llu, re-initializations %llu; unsorted input rows %llu\n",
		     rows, (unsigned long long)c.ranges, (unsigned long long)c.ranges_applied,
		     (unsigned long long)c.ranges_gated, (unsigned long long)c.ranges_garbage,
		     (unsigned long long)c.ranges_unknown_beacon, (unsigned long long)c.vio_jumps,
		     (unsigned long long)c.vio_resets, (unsigned long long)c.vio_resets_carried,
		     (unsigned long long)c.heading_updates, (unsigned long long)c.resamples,
		     (unsigned long long)c.reinits, (unsigned long long)unsorted);
	const std::string fallback =
		c.mag_map_calibrated_fallback
			? ": the mean of the map's " +
				  std::to_string(c.mag_calibration_fallback_of) +
				  " for other platform calibration states"
			: std::string();
	std::fprintf(stderr,
		     "replay: final VIO scale %.4f; magnetometer %llu samples (%llu "
		     "rejected, %llu "
		     "disturbed windows, %llu heading lookups off the map, %llu corrected by "
		     "the map's device calibration%s)\n",
		     scale, (unsigned long long)c.mag, (unsigned long long)c.mag_rejected,
		     (unsigned long long)c.mag_windows_disturbed,
		     (unsigned long long)c.heading_no_map, (unsigned long long)c.mag_map_calibrated,
		     fallback.c_str());
	std::fprintf(stderr, "replay: ranges' log-likelihood %.3f over %llu applied (mean %.4f)\n",
		     c.range_log_likelihood, (unsigned long long)c.ranges_applied,
		     c.ranges_applied
			     ? c.range_log_likelihood / static_cast<double>(c.ranges_applied)
			     : 0.0);
	const double nt = c.ranges_tracking ? static_cast<double>(c.ranges_tracking) : 1.0;
	std::fprintf(
		stderr,
		"replay: tracking %llu ranges, after %.1f%% of them within %.1f m of the height "
		"band's top, %.1f%% of its bottom\n",
		(unsigned long long)c.ranges_tracking,
		100 * static_cast<double>(c.ranges_height_top) / nt,
		EstimatorCounters::kHeightEdgeM,
		100 * static_cast<double>(c.ranges_height_bottom) / nt);
	const std::string note = height_edge_note(c, height);
	if (!note.empty()) {
		std::fprintf(stderr, "replay: warning: %s\n", note.c_str());
	}
}

// A map of another site's frame gives headings from the wrong cells: say so. The run goes on:
// a map is a prior, and a frame moved by a beacon or two is still the site's. (A map from
// before version 3 has no frame to compare.)
void warn_frame(const std::vector<BeaconPos> &map_beacons, const std::string &map_file,
		const std::vector<BeaconPos> &beacons, const std::string &beacons_source)
{
	if (map_beacons.empty()) {
		return;
	}
	const FrameCheck fc = compare_frames(map_beacons, map_file, beacons, beacons_source);
	if (fc.other_site) {
		std::fprintf(
			stderr,
			"lodestone replay: warning: the map was built in another beacon frame: "
			"%s; its headings will be wrong here\n",
			fc.why.c_str());
	}
	for (const auto &m : fc.moved) {
		std::fprintf(stderr, "lodestone replay: warning: %s\n", m.c_str());
	}
}

// Through the wire for real: encode to bytes and decode again (the path the daemon's inputs
// take; it also keeps the compiler from folding float round trips away).
void wire_round_trip(ls_envelope &env)
{
	std::uint8_t buf[LS_FRAME_MAX_PAYLOAD];
	std::size_t n = 0;
	if (ls_msg_encode(&env, buf, sizeof(buf), &n) != 0 || ls_msg_decode(buf, n, &env) != 0) {
		throw std::runtime_error("wire round trip failed");
	}
}

// Feed a SessionCore and write the rows the phone would write.
struct WireRun {
	session::SessionCore &core;
	io::PoseCsv &csv;
	bool wire_out;
	bool bytes; // also encode and decode each message (exact for every field: the same rows)
	std::size_t rows = 0;
	PoseOutput last{};

	void feed(ls_envelope &env)
	{
		lodestone_v1_PoseEstimate out{};
		const unsigned r = core.feed(env, out);
		if (r & session::reason_vio) {
			if (wire_out) {
				ls_envelope e{};
				e.which_body = lodestone_v1_Envelope_pose_tag;
				e.body.pose = out;
				if (bytes) {
					wire_round_trip(e);
				}
				last = session::pose_from_msg(e.body.pose);
			} else {
				last = core.pose();
			}
			csv.write(last);
			rows++;
		}
	}
};

int replay_slam3d_wire(const Args &a, const io::Trace &tr, const io::ReplayOptions &opt,
		       const EstimatorConfig &cfg, const MagMap *map, const std::string &out)
{
	std::vector<BeaconPos> beacons;
	for (const auto &b : io::replay_beacons(tr, opt)) {
		// single precision, as BeaconInfo and the store carry it
		beacons.push_back({b.id, static_cast<float>(b.x), static_cast<float>(b.y),
				   static_cast<float>(b.z)});
	}
	if (beacons.empty()) {
		throw UsageError("lodestone replay: no beacons left after --exclude-beacon");
	}
	// The rows are the poses that answer VIO; the daemon's pose after every range (for the
	// phone's latency) reads the cloud without changing it, so the replay skips that O(N) work.
	session::SessionOptions so;
	so.pose_after_range = false;
	session::SessionCore core(cfg, beacons, map, so);
	io::PoseCsv csv(out);
	WireRun run{core, csv, true, a.has("wire")};
	std::uint32_t seq = 0;
	auto prog = std::make_unique<Progress>("replay");
	const std::size_t n_events = tr.events.size();
	std::size_t done = 0;
	for (const auto &e : tr.events) {
		if ((++done & 4095) == 0) {
			(*prog)(static_cast<double>(done) / static_cast<double>(n_events));
		}
		if (e.t < opt.start_at || e.t > opt.stop_at) {
			continue;
		}
		bool skip = false;
		for (const auto &w : opt.exclude) {
			skip = skip || (e.t >= w.first && e.t < w.second);
		}
		if (skip) {
			continue;
		}
		ls_envelope env{};
		env.seq = ++seq;
		switch (e.kind) {
		case io::TraceEvent::vio:
			env.which_body = lodestone_v1_Envelope_vio_tag;
			session::vio_to_msg(tr.vio[e.index], env.body.vio);
			break;
		case io::TraceEvent::mag:
			env.which_body = lodestone_v1_Envelope_mag_tag;
			session::mag_to_msg(tr.mag[e.index], env.body.mag);
			break;
		case io::TraceEvent::range: {
			const RangeInput &r = tr.ranges[e.index];
			if (opt.exclude_beacon && r.beacon == *opt.exclude_beacon) {
				continue;
			}
			env.which_body = lodestone_v1_Envelope_range_tag;
			session::range_to_msg(r, session::s_to_us(r.t), 1, env.body.range);
			break;
		}
		}
		if (run.bytes) {
			wire_round_trip(env);
		}
		run.feed(env);
	}
	prog.reset();
	csv.close();
	if (!a.has("quiet")) {
		print_counters(core.estimator_counters(), run.rows, run.last.scale,
			       tr.unsorted_rows, cfg.height);
	}
	return 0;
}

int replay_lodestone(const Args &a, const std::string &out)
{
	std::vector<std::uint8_t> data;
	std::string config, device;
	std::function<std::shared_ptr<MagMap>(std::uint32_t)> map_of;
	std::shared_ptr<MagMap> file_map;
	std::vector<BeaconPos> map_beacons;
	if (a.has("map")) {
		file_map =
			std::make_shared<MagMap>(io::read_magmap(a.required("map"), &map_beacons));
	}
	if (a.has("trace") == a.has("store")) {
		throw UsageError("lodestone replay --format lodestone: give --trace FILE.lsr or "
				 "--store FILE.db --session ID");
	}
	if (a.has("trace")) {
		const std::string path = a.required("trace");
		std::ifstream in(path, std::ios::binary);
		if (!in) {
			throw io::InputError(path, 0, "cannot open");
		}
		data.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
		map_of = [&](std::uint32_t) { return file_map; };
	} else {
#ifdef LODESTONE_HAVE_STORE
		const std::string sid = a.required("session");
		const std::string num = !sid.empty() && sid[0] == 's' ? sid.substr(1) : sid;
		unsigned long long id = 0;
		if (!io::parse_uint(num, id)) {
			throw UsageError(
				"lodestone replay: --session: expected a session id (s12 or 12)");
		}
		auto st = std::make_shared<store::Store>(a.required("store"),
							 store::Store::Mode::read_only);
		auto rec = st->recording(id);
		if (!rec) {
			throw io::InputError(a.required("store"), 0,
					     "no recording of session s" + std::to_string(id) +
						     " (lodestoned records with store.record = 1)");
		}
		data = std::move(rec->frames);
		config = rec->config;
		device = rec->device; // the session's device: its calibrations, as live
		map_of = [st, file_map](std::uint32_t v) -> std::shared_ptr<MagMap> {
			if (file_map) {
				return file_map;
			}
			if (v == 0) {
				return nullptr;
			}
			auto m = st->map_snapshot(v);
			if (!m) {
				std::fprintf(stderr,
					     "replay: map version %u is not in the store any more: "
					     "replaying without it (poses may differ)\n",
					     v);
				return nullptr;
			}
			return std::make_shared<MagMap>(std::move(*m));
		};
#else
		throw UsageError(
			"lodestone replay: --store needs a build with the service (SQLite); "
			"export the recording with `lodestone recording export`");
#endif
	}
	// settings: the daemon's (recorded), then this command line's
	EstimatorConfig cfg;
	cfg.mag_device = device;
	session::SessionOptions so;
	std::size_t b = 0;
	while (b < config.size()) {
		auto e = config.find('\n', b);
		if (e == std::string::npos) {
			e = config.size();
		}
		const std::string line = config.substr(b, e - b);
		b = e + 1;
		const auto eq = line.find('=');
		if (eq == std::string::npos) {
			continue;
		}
		const std::string k = line.substr(0, eq), v = line.substr(eq + 1);
		if (k == "session.relay_latency_us") {
			so.relay_latency_us = std::strtoll(v.c_str(), nullptr, 10);
		} else if (k == "seed") {
			cfg.seed = std::strtoull(v.c_str(), nullptr, 10);
		} else if (k == "scalar") {
			cfg.scalar = v == "double" ? Scalar::dbl : Scalar::fixed;
		} else if (!set_estimator_config(cfg, k, v).empty()) {
			std::fprintf(stderr, "replay: recorded setting %s ignored (unknown here)\n",
				     line.c_str());
		}
	}
	if (a.has("particles")) {
		cfg.particles = static_cast<std::size_t>(a.integer("particles", 10000, 1, 1 << 17));
	}
	if (a.has("seed")) {
		cfg.seed = static_cast<std::uint64_t>(a.integer("seed", 1, 0, (1ll << 62)));
	}
	if (a.has("scalar")) {
		cfg.scalar = a.choice("scalar", {"fixed", "double"}, "fixed") == "fixed"
				     ? Scalar::fixed
				     : Scalar::dbl;
	}
	for (const auto &kv : a.all("set")) {
		const auto eq = kv.find('=');
		const std::string err =
			eq == std::string::npos
				? "expected KEY=VALUE"
				: set_estimator_config(cfg, kv.substr(0, eq), kv.substr(eq + 1));
		if (!err.empty()) {
			std::string m = "lodestone replay: --set ";
			m += kv;
			m += ": ";
			m += err;
			throw UsageError(m);
		}
	}

	// First pass for the header (beacons, first map version), second for the inputs.
	const auto info =
		session::read_recording(data.data(), data.size(), [](const ls_envelope &) {});
	const std::string source = a.has("trace") ? a.required("trace") : a.required("store");
	if (info.beacons.empty()) {
		throw io::InputError(source, 0, "the recording has no beacon map");
	}
	warn_frame(map_beacons, a.has("map") ? a.required("map") : std::string(), info.beacons,
		   source + " (its beacon map)");
	std::shared_ptr<MagMap> map = map_of(info.map_version);
	if (cfg.mag_device.empty()) {
		cfg.mag_device = info.device; // an exported recording: its Hello
	}
	session::SessionCore core(cfg, info.beacons, map ? map.get() : nullptr, so);
	io::PoseCsv csv(out);
	WireRun run{core, csv, !a.has("exact"), a.has("wire")};
	(void)session::read_recording(data.data(), data.size(), [&](const ls_envelope &e) {
		if (e.which_body == lodestone_v1_Envelope_welcome_tag) {
			map = map_of(e.body.welcome.map_version); // the session switched maps here
			core.set_map(map ? map.get() : nullptr);
			return;
		}
		ls_envelope env = e;
		run.feed(env);
	});
	csv.close();
	if (!a.has("quiet")) {
		std::fprintf(stderr,
			     "replay: session %s, %llu inputs, %llu damaged frames skipped\n",
			     info.session_id.c_str(), (unsigned long long)info.inputs,
			     (unsigned long long)info.bad_frames);
		print_counters(core.estimator_counters(), run.rows, run.last.scale, 0, cfg.height);
	}
	return 0;
}

} // namespace

int cmd_replay(int argc, char **argv)
{
	const Args a("lodestone replay", argc, argv, 2,
		     {{"format", true},
		      {"trace", true},
		      {"store", true},
		      {"session", true},
		      {"exclude-beacon", true},
		      {"map", true},
		      {"start-at", true},
		      {"stop-at", true},
		      {"particles", true},
		      {"seed", true},
		      {"scalar", true},
		      {"out", true},
		      {"quiet", false},
		      {"wire", false},
		      {"exact", false},
		      {"set", true, true},
		      {"diag", true}});
	const std::string format = a.choice("format", {"slam3d", "lodestone"}, "slam3d");
	const std::string out = a.required("out");
	if (format == "lodestone") {
		return replay_lodestone(a, out);
	}
	const std::string dir = a.required("trace");
	EstimatorConfig cfg = estimator_config(a);
	io::ReplayOptions opt;
	if (a.has("exclude-beacon")) {
		opt.exclude_beacon =
			static_cast<std::uint32_t>(a.integer("exclude-beacon", 0, 0, 0xFFFFFFFFll));
	}
	opt.start_at = a.number("start-at", -1e300);
	opt.stop_at = a.number("stop-at", 1e300);
	if (!(opt.start_at < opt.stop_at)) {
		throw UsageError("lodestone replay: --start-at must come before --stop-at");
	}
	std::unique_ptr<MagMap> map;
	std::vector<BeaconPos> map_beacons;
	if (a.has("map")) {
		map = std::make_unique<MagMap>(io::read_magmap(a.required("map"), &map_beacons));
	}
	const io::Trace tr = io::read_slam3d(dir);
	if (!tr.has_mag) {
		std::fprintf(
			stderr,
			"lodestone replay: warning: %s/mag.csv is missing: no magnetometer, so "
			"the heading comes from the ranges and VIO's motion alone%s\n",
			dir.c_str(), a.has("map") ? " (the map goes unused)" : "");
	}
	warn_frame(map_beacons, a.has("map") ? a.required("map") : std::string(), tr.beacons,
		   dir + "/deploy.csv");
	if (opt.exclude_beacon) {
		// A beacon the deploy file does not have would exclude nothing, silently: a typo
		// would score the filter with every beacon.
		std::string ids;
		bool found = false;
		for (const auto &b : tr.beacons) {
			found = found || b.id == *opt.exclude_beacon;
			ids += (ids.empty() ? "" : ", ") + std::to_string(b.id);
		}
		if (!found) {
			throw UsageError("lodestone replay: --exclude-beacon " +
					 std::to_string(*opt.exclude_beacon) + ": " + dir +
					 "/deploy.csv has no such beacon (its ids: " + ids + ")");
		}
	}
	if (opt.start_at > tr.t_last || opt.stop_at < tr.t_first) {
		std::fprintf(stderr,
			     "lodestone replay: warning: --start-at/--stop-at leave none of the "
			     "recording (%.3f to %.3f): the output has no rows\n",
			     tr.t_first, tr.t_last);
	}
	if (a.has("wire") && a.has("exact")) {
		throw UsageError("lodestone replay: --wire and --exact exclude each other");
	}
	if (a.has("diag") && !a.has("exact")) {
		throw UsageError("lodestone replay: --diag goes with --exact");
	}
	if (!a.has("exact")) {
		return replay_slam3d_wire(a, tr, opt, cfg, map.get(), out);
	}
	const auto beacons = io::replay_beacons(tr, opt);
	if (beacons.empty()) {
		throw UsageError("lodestone replay: no beacons left after --exclude-beacon");
	}
	Estimator est(cfg, beacons, map.get());
	io::PoseCsv csv(out);
	// --diag FILE: the estimator's inner state per row, for people tuning or debugging it
	FILE *diag = nullptr;
	if (a.has("diag")) {
		diag = std::fopen(a.required("diag").c_str(), "w");
		if (!diag) {
			throw io::InputError(a.required("diag"), 0, "cannot create");
		}
		std::fprintf(diag, "t,scale,sigma_z,status\n");
	}
	std::size_t rows = 0;
	PoseOutput last{};
	{
		Progress prog("replay");
		io::replay(
			tr, est, opt,
			[&](const PoseOutput &p) {
				csv.write(p);
				rows++;
				last = p;
				if (diag) {
					std::fprintf(diag, "%.6f,%.4f,%.4f,%d\n", p.t, p.scale,
						     p.sigma_z, static_cast<int>(p.status));
				}
			},
			[&](double f) { prog(f); });
	}
	csv.close();
	if (diag) {
		std::fclose(diag);
	}
	if (!a.has("quiet")) {
		print_counters(est.counters(), rows, last.scale, tr.unsorted_rows, cfg.height);
	}
	return 0;
}

} // namespace lodestone::cli
