// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone phone --connect HOST:PORT --token TOKEN
//                 (--format slam3d --trace DIR | --scenario NAME)
//                 [--speed X] [--count N] [--out FILE.csv] [--duration S] [--seed S]
//                 [--device-id NAME] [--tls] [--ca FILE] [--server-name NAME]
//                 [--reconnect] [--stall] [--create-anchor ID,X,Y,Z[,PAYLOAD] ...]
//                 [--wait-anchor ID ...] [--timeout S] [--quiet]
//                 [--ble --tag ADDR [--adapter hciN] | --hid [--hid-path /dev/hidrawN]]
//
// --ble / --hid: the ranges come from a real tag instead of the scenario or trace — its GATT
// relay over Bluetooth LE (transport/ble.hpp) or its USB HID gadget (transport/hid.hpp), read on
// a thread of their own — and each RangeReport is forwarded unchanged (the tag's seq and
// tag_time_us), exactly as an app relays them; VIO and magnetometer still come from the
// scenario or trace, whose own ranges are then not sent. The exit JSON gains "tag": the
// relay's counters (ranges forwarded, bad input skipped, sequence gaps, connections).
// One phone only (--count 1).
//
// A simulator of the phone app, built on liblodestone-client (what an iOS/Android app links):
// connect, Hello with the token, stream VioPose, MagSample and the tag's relayed RangeReports
// — from a recorded trace or the scenario walker (sim/scenario.hpp) — in real time
// (--speed 1), faster (--speed 10) or as fast as the daemon takes them (--speed 0); receive
// poses and content; convert each anchor from F_BEAC into the session's F_AR with the newest
// pose and report where it would render it.
//
// --count N runs N phones in one process, each its own session (sub-device ":k" of the
// token's device; scenario phones walk with seed S+k-1). --out FILE.csv gets the poses that
// answered VIO samples, in `lodestone replay`'s columns; with N > 1 phone k >= 2 writes
// FILE-k.csv. At exit one JSON line on stdout:
//   sent, received            envelopes sent, poses received (all phones)
//   lost                      messages lost either way: gaps in the daemon's seq, and what
//                             the daemon reports it lost, dropped (queue, rate) of ours
//   misordered                duplicates and out-of-order either way, and poses answering
//                             an older input than the pose before
//   latency_p50/p99/max_ms    from sending a range to receiving the pose it produced
//   ... plus per-kind counts, reconnects, errors, anchors (with their F_AR position)
// --stall: read nothing until everything is sent (a hung app): the daemon must drop its poses,
// nobody else's. --reconnect: on a lost connection keep reconnecting and go on streaming.
//
// World scenarios (hw/sim/world: cafe, office, large, or a .scn file; any --scenario name the
// service's own walker does not know): the phones of one process walk one world (--seed: the
// same building in every process), phone k as walker --walker + k - 1, surveying the floor with
// --explore; ranges at the measurement level, or with --radio from the firmware of the beacons
// and of these phones' tags on simulated DW1000s sharing the air. The app runs --duration
// seconds from the walk's start; the phone clock starts at 1000 s, each tag's clock 500 s
// earlier and 20 ppm fast. Each pose answering a VIO sample is compared with the world's truth:
// --status FILE is rewritten (atomically) every 0.2 s with one JSON line per phone (device,
// state, t, position and heading error, ranges, time to fix), and the exit JSON has "truth":
// per phone location_p80_m over the converged poses, the final errors, the heading error a
// second after the start (acquisition) and the time to fix (0.5 m and 10°, held 0.5 s).
#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <deque>
#include <memory>
#include <mutex>
#include <poll.h>
#include <sys/socket.h>
#include <string>
#include <thread>
#include <time.h>
#include <vector>

#include "cli/common.hpp"
#include "io/error.hpp"
#include "io/replay.hpp"
#include "io/slam3d.hpp"
#include "lodestone_client.h"
#include "session/wire.hpp"
#include "sim/scenario.hpp"
#include "transport/ble.hpp"
#include "transport/hid.hpp"
#ifdef LODESTONE_HAVE_EVAL
#include "radio.hpp"
#include "stream.hpp"
#include "world.hpp"
#endif

namespace lodestone::cli
{

namespace
{

std::int64_t mono_ns()
{
	timespec ts{};
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return static_cast<std::int64_t>(ts.tv_sec) * 1000000000ll + ts.tv_nsec;
}

// One event to send.
struct Ev {
	int kind = 0; // 1 vio, 2 mag, 3 range
	double send_t = 0;
	VioInput vio{};
	MagInput mag{};
	RangeInput range{};
	std::uint64_t tag_us = 0;
	std::int64_t truth = -1; ///< VIO of a world scenario: index of its truth sample
};

class Source
{
      public:
	virtual ~Source() = default;
	/// @return false at the end
	virtual bool next(Ev &e) = 0;
	/// Truth of VIO sample @p i (Ev::truth): phone time [s], position in F_BEAC [m] and
	/// θ_AR→BEAC [rad]; false where there is none.
	virtual bool truth(std::int64_t i, double &t, double &x, double &y, double &z,
			   double &theta) const
	{
		(void)i, (void)t, (void)x, (void)y, (void)z, (void)theta;
		return false;
	}
};

class TraceSource : public Source
{
      public:
	TraceSource(std::shared_ptr<const io::Trace> tr) : tr_(std::move(tr))
	{
	}
	bool next(Ev &e) override
	{
		if (k_ >= tr_->events.size()) {
			return false;
		}
		const io::TraceEvent &t = tr_->events[k_++];
		e = Ev{};
		e.send_t = t.t;
		switch (t.kind) {
		case io::TraceEvent::vio:
			e.kind = 1;
			e.vio = tr_->vio[t.index];
			break;
		case io::TraceEvent::mag:
			e.kind = 2;
			e.mag = tr_->mag[t.index];
			break;
		case io::TraceEvent::range:
			e.kind = 3;
			e.range = tr_->ranges[t.index];
			// the recording stamped ranges on the phone's clock: the tag clock is that one
			e.tag_us = session::s_to_us(e.range.t);
			break;
		}
		return true;
	}

      private:
	std::shared_ptr<const io::Trace> tr_;
	std::size_t k_ = 0;
};

class ScenarioSource : public Source
{
      public:
	ScenarioSource(const std::string &name, std::uint64_t seed, double duration)
	    : sc_(name, seed), end_(sc_.t0() + duration)
	{
	}
	bool next(Ev &e) override
	{
		const sim::ScenarioEvent s = sc_.next();
		if (s.send_t > end_) {
			return false;
		}
		e = Ev{};
		e.send_t = s.send_t;
		switch (s.kind) {
		case sim::ScenarioEvent::kVio:
			e.kind = 1;
			e.vio = s.vio;
			break;
		case sim::ScenarioEvent::kMag:
			e.kind = 2;
			e.mag = s.mag;
			break;
		case sim::ScenarioEvent::kRange:
			e.kind = 3;
			e.range = s.range;
			e.tag_us = s.tag_time_us;
			break;
		}
		return true;
	}

      private:
	sim::Scenario sc_;
	double end_;
};

// Without the scenario's (or trace's) own ranges: a real tag supplies them.
class NoRanges : public Source
{
      public:
	explicit NoRanges(std::unique_ptr<Source> s) : s_(std::move(s))
	{
	}
	bool next(Ev &e) override
	{
		while (s_->next(e)) {
			if (e.kind != 3) {
				return true;
			}
		}
		return false;
	}

      private:
	std::unique_ptr<Source> s_;
};

std::uint64_t mono_us()
{
	return static_cast<std::uint64_t>(mono_ns() / 1000);
}

// The tag's relay, read on its own thread: RangeReports wait in a bounded queue for the send
// loop; the counters are the transport's own (short, oversize, malformed skipped; gaps).
class TagRelay
{
      public:
	TagRelay(bool ble, const transport::BleTagOptions &bo, const transport::HidTagOptions &ho)
	    : ble_(ble)
	{
		if (ble) {
			ble_tag_ = std::make_unique<transport::BleTag>(bo);
		} else {
			hid_tag_ = std::make_unique<transport::HidTag>(ho);
		}
		th_ = std::thread([this] { run(); });
	}
	~TagRelay()
	{
		stop_ = true;
		th_.join();
	}
	TagRelay(const TagRelay &) = delete;
	TagRelay &operator=(const TagRelay &) = delete;

	bool pop(lodestone_v1_RangeReport &r)
	{
		std::lock_guard<std::mutex> lk(mu_);
		if (q_.empty()) {
			return false;
		}
		r = q_.front();
		q_.pop_front();
		return true;
	}
	std::string json()
	{
		std::lock_guard<std::mutex> lk(mu_);
		return json_;
	}

      private:
	void run()
	{
		while (!stop_) {
			ls_envelope env{};
			const bool got = ble_ ? ble_tag_->read(env, 100, mono_us())
					      : hid_tag_->read(env, 100, mono_us());
			std::lock_guard<std::mutex> lk(mu_);
			if (got && env.which_body == lodestone_v1_Envelope_range_tag) {
				ranges_++;
				if (q_.size() < 4096) {
					q_.push_back(env.body.range);
				} else {
					dropped_++;
				}
			}
			char b[512];
			if (ble_) {
				const auto &s = ble_tag_->stats();
				std::snprintf(
					b, sizeof(b),
					"{\"link\":\"ble\",\"ranges\":%llu,\"dropped\":%llu,"
					"\"short\":%llu,\"oversize\":%llu,\"malformed\":%llu,"
					"\"other_handle\":%llu,\"duplicate\":%llu,"
					"\"out_of_order\":%llu,\"lost\":%llu,\"connects\":%llu,"
					"\"disconnects\":%llu,\"connect_failures\":%llu,"
					"\"connect_error\":%d,\"mtu\":%u}",
					u(ranges_), u(dropped_), u(s.short_pdus), u(s.oversize),
					u(s.malformed), u(s.other_handle), u(s.duplicate),
					u(s.out_of_order), u(s.lost), u(s.connects),
					u(s.disconnects), u(s.connect_failures),
					s.last_connect_error, ble_tag_->mtu());
			} else {
				const auto &s = hid_tag_->stats();
				std::snprintf(
					b, sizeof(b),
					"{\"link\":\"hid\",\"ranges\":%llu,\"dropped\":%llu,"
					"\"short\":%llu,\"oversize\":%llu,\"bad_length\":%llu,"
					"\"malformed\":%llu,\"duplicate\":%llu,\"out_of_order\":%"
					"llu,"
					"\"lost\":%llu,\"opens\":%llu,\"unplugs\":%llu}",
					u(ranges_), u(dropped_), u(s.short_reports), u(s.oversize),
					u(s.bad_length), u(s.malformed), u(s.duplicate),
					u(s.out_of_order), u(s.lost), u(s.opens), u(s.unplugs));
			}
			json_ = b;
		}
	}
	static unsigned long long u(std::uint64_t v)
	{
		return static_cast<unsigned long long>(v);
	}

	bool ble_;
	std::unique_ptr<transport::BleTag> ble_tag_;
	std::unique_ptr<transport::HidTag> hid_tag_;
	std::atomic<bool> stop_{false};
	std::mutex mu_;
	std::deque<lodestone_v1_RangeReport> q_;
	std::uint64_t ranges_ = 0, dropped_ = 0;
	std::string json_ = "{}";
	std::thread th_;
};

#ifdef LODESTONE_HAVE_EVAL
constexpr double kPhoneEpoch_s = 1000; // the phone clock when the walk starts
constexpr double kTagEarlier_s = 500;  // the tag booted this much earlier
constexpr double kTagPpm = 20;         // and its crystal runs this fast (DW1000: ±20 ppm)
constexpr double kRelay_s = 0.02;      // tag -> phone over BLE

// One world, walked by this process's phones.
struct WorldRun {
	world::Scenario sc;
	std::unique_ptr<world::World> w;
	std::vector<world::Trajectory> walks;
	std::vector<std::vector<world::RangeSample>> ranges;
	std::vector<world::PhoneSession> sessions;
	std::vector<world::PhoneHardware> hardware;
	bool radio = false;

	WorldRun(const std::string &name, std::uint64_t seed, int first_walker, int count,
		 double duration, bool explore, bool want_radio, bool quiet)
	    : sc(world::load_scenario(world::find_scenario(name)))
	{
		w = std::make_unique<world::World>(sc, seed);
		for (int k = 0; k < count; k++) {
			walks.push_back(w->walk(first_walker + k, duration, explore));
		}
		radio = want_radio &&
			static_cast<int>(sc.beacons.size()) <= world::radio_max_beacons();
		if (want_radio && !radio && !quiet) {
			std::fprintf(stderr,
				     "lodestone phone: %zu beacons exceed a tag's list (%d): "
				     "measurement-level ranges\n",
				     sc.beacons.size(), world::radio_max_beacons());
		}
		if (radio) {
			if (!quiet) {
				std::fprintf(
					stderr,
					"lodestone phone: the firmware of %zu beacons and %d tags "
					"on simulated DW1000s, %.0f s of virtual time...\n",
					sc.beacons.size(), count, duration);
			}
			std::vector<const world::Trajectory *> tp;
			for (const auto &t : walks) {
				tp.push_back(&t);
			}
			ranges = world::radio_ranges(*w, tp, duration, seed);
		} else {
			for (int k = 0; k < count; k++) {
				ranges.push_back(w->ranges(first_walker + k,
							   walks[static_cast<std::size_t>(k)], 0,
							   duration));
			}
		}
		for (int k = 0; k < count; k++) {
			hardware.push_back(w->phone(first_walker + k));
			sessions.push_back(w->session(first_walker + k,
						      walks[static_cast<std::size_t>(k)], 0,
						      duration, 0));
		}
	}
};

class WorldSource : public Source
{
      public:
	WorldSource(const WorldRun &run, std::size_t k, double duration)
	    : s_(run.sessions[k]), hw_(run.hardware[k]),
	      stream_(s_, run.ranges[k], 0, duration, kRelay_s, kPhoneEpoch_s - kTagEarlier_s,
		      kTagPpm)
	{
	}
	bool next(Ev &e) override
	{
		world::PhoneEvent pe;
		if (!stream_.next(pe)) {
			return false;
		}
		e = Ev{};
		e.send_t = kPhoneEpoch_s + pe.send_t;
		switch (pe.kind) {
		case world::PhoneEvent::vio: {
			const auto &v = s_.vio[pe.index];
			e.kind = 1;
			e.vio.t = kPhoneEpoch_s + v.t;
			e.vio.px = v.px, e.vio.py = v.py, e.vio.pz = v.pz;
			e.vio.qw = v.qw, e.vio.qx = v.qx, e.vio.qy = v.qy, e.vio.qz = v.qz;
			e.vio.tracking = v.limited ? Tracking::limited : Tracking::normal;
			e.truth = static_cast<std::int64_t>(pe.index);
			break;
		}
		case world::PhoneEvent::mag: {
			const auto &m = s_.mag[pe.index];
			e.kind = 2;
			e.mag = {kPhoneEpoch_s + m.t, m.bx, m.by, m.bz, true};
			e.mag.platform_bias[0] = hw_.platform_bias_ut.x;
			e.mag.platform_bias[1] = hw_.platform_bias_ut.y;
			e.mag.platform_bias[2] = hw_.platform_bias_ut.z;
			e.mag.has_platform_bias = true;
			break;
		}
		case world::PhoneEvent::range: {
			const auto &r = stream_.range(pe);
			e.kind = 3;
			e.range.t = kPhoneEpoch_s + r.t;
			e.range.beacon = r.beacon;
			e.range.range_m = r.range_m;
			e.range.nlos = r.nlos_hint;
			e.range.seq = r.seq;
			e.tag_us = pe.tag_time_us;
			break;
		}
		}
		return true;
	}
	bool truth(std::int64_t i, double &t, double &x, double &y, double &z,
		   double &theta) const override
	{
		if (i < 0 || static_cast<std::size_t>(i) >= s_.truth.size()) {
			return false;
		}
		const world::SessionTruth &g = s_.truth[static_cast<std::size_t>(i)];
		t = kPhoneEpoch_s + g.t, x = g.x, y = g.y, z = g.z, theta = g.theta;
		return true;
	}

      private:
	const world::PhoneSession &s_;
	const world::PhoneHardware &hw_;
	world::PhoneStream stream_;
};
#endif

// A phone's pose against the world's truth (world scenarios).
struct TruthTrack {
	double t = NAN, pos_err = NAN, head_err = NAN, acquire_err = NAN;
	double x0 = NAN, y0 = NAN; ///< where the phone's first pose was, truly [m]
	double fix_s = -1, fix_from = -1;
	std::vector<float> errs; ///< position error of every converged pose [m]
};

struct Anchor {
	lsc_anchor a{};
	bool have_ar = false;
	float ar[3] = {0, 0, 0};
};

struct Phone {
	int index = 0;
	std::string device;
	lsc_client *c = nullptr;
	std::unique_ptr<Source> src;
	std::unique_ptr<io::PoseCsv> csv;
	bool have_ev = false, ended = false, done = false, stats_asked = false, stats_got = false;
	Ev ev;
	double t0 = 0;
	// per connection: kind and send time of each seq
	std::vector<std::uint8_t> kind;
	std::vector<std::int64_t> sent_ns;
	std::vector<std::int64_t> truth; ///< per seq: the VIO's truth index (world scenarios)

	/// Note message @p seq as sent at @p now (every send path: the three arrays grow together).
	void sent_as(std::uint32_t seq, std::uint8_t k, std::int64_t now, std::int64_t truth_index)
	{
		if (kind.size() <= seq) {
			kind.resize(seq + 1024, 0);
			sent_ns.resize(seq + 1024, 0);
			truth.resize(seq + 1024, -1);
		}
		kind[seq] = k;
		sent_ns[seq] = now;
		truth[seq] = truth_index;
	}
	TruthTrack tt;
	std::uint32_t last_expect = 0; // seq of the last vio/range sent
	std::uint32_t last_input_seq = 0;
	std::int64_t last_pose_ns = 0, ended_ns = 0, stats_asked_ns = 0;
	// counts
	std::uint64_t sent = 0, sent_vio = 0, sent_mag = 0, sent_range = 0, received = 0, rows = 0,
		      regressions = 0, errors = 0, reconnects = 0, content = 0;
	lsc_link_stats server{}, down{};
	std::vector<float> latency_ms;
	lsc_pose pose{};
	bool have_pose = false;
	std::vector<Anchor> anchors;
	std::string session;
	std::uint32_t map_version = 0; ///< Welcome.map_version of the newest connection
	int pfd = -1;                  // index in this turn's poll set
};

void add(lsc_link_stats &a, const lsc_link_stats &b)
{
	a.frames_ok += b.frames_ok;
	a.frames_bad_crc += b.frames_bad_crc;
	a.frames_malformed += b.frames_malformed;
	a.messages_duplicate += b.messages_duplicate;
	a.messages_out_of_order += b.messages_out_of_order;
	a.messages_dropped_queue += b.messages_dropped_queue;
	a.messages_dropped_rate += b.messages_dropped_rate;
	a.messages_lost += b.messages_lost;
	a.messages_unsupported += b.messages_unsupported;
}

/// The @p q quantile (nearest rank) of @p v.
double pct_of(std::vector<float> v, double q)
{
	if (v.empty()) {
		return NAN;
	}
	std::sort(v.begin(), v.end());
	std::size_t i = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size())));
	i = std::min(std::max<std::size_t>(i, 1), v.size()) - 1;
	return static_cast<double>(v[i]);
}

std::string json_str(const std::string &s)
{
	std::string o = "\"";
	for (char ch : s) {
		if (ch == '"' || ch == '\\') {
			o += '\\';
		}
		if (static_cast<unsigned char>(ch) >= 0x20) {
			o += ch;
		}
	}
	return o + "\"";
}

struct AnchorSpec {
	std::string id;
	float x, y, z;
	std::string payload;
};

AnchorSpec parse_anchor(const std::string &s)
{
	std::vector<std::string> f;
	std::size_t b = 0;
	for (;;) {
		const auto comma = s.find(',', b);
		f.push_back(
			s.substr(b, comma == std::string::npos ? std::string::npos : comma - b));
		if (comma == std::string::npos || f.size() == 4) {
			if (comma != std::string::npos) {
				f.push_back(s.substr(comma + 1));
			}
			break;
		}
		b = comma + 1;
	}
	double v[3];
	if (f.size() < 4 || f[0].size() > 36 || !io::parse_double(f[1], v[0]) ||
	    !io::parse_double(f[2], v[1]) || !io::parse_double(f[3], v[2])) {
		throw UsageError(
			"lodestone phone: --create-anchor: expected ID,X,Y,Z[,PAYLOAD], got '" + s +
			"'");
	}
	return {f[0], static_cast<float>(v[0]), static_cast<float>(v[1]), static_cast<float>(v[2]),
		f.size() > 4 ? f[4] : ""};
}

} // namespace

int cmd_phone(int argc, char **argv)
{
	const Args a("lodestone phone", argc, argv, 2,
		     {{"connect", true},
		      {"token", true},
		      {"format", true},
		      {"trace", true},
		      {"scenario", true},
		      {"speed", true},
		      {"count", true},
		      {"out", true},
		      {"duration", true},
		      {"seed", true},
		      {"device-id", true},
		      {"tls", false},
		      {"ca", true},
		      {"server-name", true},
		      {"reconnect", false},
		      {"stall", false},
		      {"create-anchor", true, true},
		      {"wait-anchor", true, true},
		      {"timeout", true},
		      {"walker", true},
		      {"explore", false},
		      {"radio", false},
		      {"status", true},
		      {"quiet", false},
		      {"ble", false},
		      {"hid", false},
		      {"tag", true},
		      {"adapter", true},
		      {"hid-path", true}});
	const std::string connect = a.required("connect");
	const std::string token = a.required("token");
	const auto colon = connect.rfind(':');
	if (colon == std::string::npos || colon == 0 || colon + 1 >= connect.size()) {
		throw UsageError("lodestone phone: --connect: expected HOST:PORT, got '" + connect +
				 "'");
	}
	const std::string host = connect.substr(0, colon), port = connect.substr(colon + 1);
	if (a.has("trace") == a.has("scenario")) {
		throw UsageError(
			"lodestone phone: give --format slam3d --trace DIR or --scenario NAME");
	}
	if (a.has("trace")) {
		a.choice("format", {"slam3d"}, "slam3d");
	} else if (a.has("format")) {
		throw UsageError("lodestone phone: --format goes with --trace");
	}
	const double speed = a.number("speed", 1.0);
	if (!(speed >= 0)) {
		throw UsageError(
			"lodestone phone: --speed: expected >= 0 (0: as fast as possible)");
	}
	const int count = static_cast<int>(a.integer("count", 1, 1, 4096));
	const double duration = a.number("duration", 60.0);
	const std::uint64_t seed = static_cast<std::uint64_t>(a.integer("seed", 1, 0, 1ll << 40));
	const double timeout_s = a.number("timeout", 30.0);
	const bool quiet = a.has("quiet"), stall = a.has("stall"), reconnect = a.has("reconnect");
	std::vector<AnchorSpec> creates;
	for (const auto &s : a.all("create-anchor")) {
		creates.push_back(parse_anchor(s));
	}
	const std::vector<std::string> waits = a.all("wait-anchor");
	const bool ble = a.has("ble"), hid = a.has("hid");
	if (ble && hid) {
		throw UsageError("lodestone phone: --ble or --hid, not both");
	}
	if ((ble || hid) && count != 1) {
		throw UsageError("lodestone phone: --ble/--hid relay one tag: --count 1");
	}
	if (ble && !a.has("tag")) {
		throw UsageError("lodestone phone: --ble needs --tag ADDR");
	}
	transport::BleTagOptions bo;
	bo.tag = a.get("tag", "");
	bo.adapter = a.get("adapter", "hci0");
	transport::HidTagOptions ho;
	ho.path = a.get("hid-path", "");

	std::shared_ptr<const io::Trace> trace;
	if (a.has("trace")) {
		trace = std::make_shared<const io::Trace>(io::read_slam3d(a.required("trace")));
	}
	const std::string scenario = a.get("scenario", "");
	bool world_scenario = false;
	if (!scenario.empty()) {
		try {
			sim::Scenario probe(scenario, seed);
		} catch (const std::invalid_argument &e) {
			world_scenario = true;
#ifndef LODESTONE_HAVE_EVAL
			throw UsageError(std::string("lodestone phone: --scenario: ") + e.what());
#endif
		}
	}
	if (!world_scenario && (a.has("walker") || a.has("explore") || a.has("radio"))) {
		throw UsageError("lodestone phone: --walker, --explore and --radio go with a world "
				 "scenario (cafe, office, large, FILE.scn)");
	}
	const std::string status_path = a.get("status", "");
#ifdef LODESTONE_HAVE_EVAL
	std::unique_ptr<WorldRun> wrun;
	if (world_scenario) {
		const int walker = static_cast<int>(a.integer("walker", 1, 1, 64));
		try {
			wrun = std::make_unique<WorldRun>(scenario, seed, walker - 1, count,
							  duration, a.has("explore"),
							  a.has("radio"), quiet);
		} catch (const world::ScenarioError &e) {
			throw UsageError(std::string("lodestone phone: --scenario: ") + e.what());
		}
	}
#endif

	lsc_options o{};
	o.host = host.c_str();
	o.port = port.c_str();
	o.token = token.c_str();
	o.software = "lodestone-phone/0.1.0";
	o.tls = a.has("tls") ? 1 : 0;
	const std::string ca = a.get("ca", ""), sni = a.get("server-name", "");
	o.tls_ca_file = ca.empty() ? nullptr : ca.c_str();
	o.tls_server_name = sni.empty() ? nullptr : sni.c_str();
	o.timeout_ms = 10000;
	o.max_pending = 1u << 20;

	std::vector<Phone> phones(static_cast<std::size_t>(count));
	const std::string base = a.get("device-id", "");
	for (int k = 0; k < count; k++) {
		Phone &p = phones[static_cast<std::size_t>(k)];
		p.index = k + 1;
		p.device = count == 1 ? base : base + ":" + std::to_string(k + 1);
		if (trace) {
			p.src = std::make_unique<TraceSource>(trace);
#ifdef LODESTONE_HAVE_EVAL
		} else if (wrun) {
			p.src = std::make_unique<WorldSource>(*wrun, static_cast<std::size_t>(k),
							      duration);
#endif
		} else {
			p.src = std::make_unique<ScenarioSource>(
				scenario, seed + static_cast<std::uint64_t>(k), duration);
		}
		if (ble || hid) {
			p.src = std::make_unique<NoRanges>(std::move(p.src));
		}
		if (a.has("out")) {
			std::string path = a.required("out");
			if (k > 0) {
				const auto dot = path.rfind('.');
				std::string suffix = "-";
				suffix += std::to_string(k + 1);
				if (dot == std::string::npos || dot < path.rfind('/') + 1) {
					path += suffix;
				} else {
					path.insert(dot, suffix);
				}
			}
			p.csv = std::make_unique<io::PoseCsv>(path);
		}
	}

	auto open = [&](Phone &p) -> bool {
		char err[256] = "";
		lsc_options oo = o;
		oo.device_id = p.device.c_str();
		const int rc = lsc_connect(&oo, &p.c, err, sizeof(err));
		if (rc < 0) {
			if (!quiet) {
				std::fprintf(stderr, "lodestone phone %d: %s\n", p.index, err);
			}
			return false;
		}
		p.session = lsc_session_id(p.c);
		p.map_version = lsc_map_version(p.c);
		p.kind.assign(1, 0);
		p.sent_ns.assign(1, 0);
		p.truth.assign(1, -1);
		p.last_input_seq = 0;
		return true;
	};
	auto open_retry = [&](Phone &p) -> bool {
		const std::int64_t until = mono_ns() + static_cast<std::int64_t>(timeout_s * 1e9);
		while (!open(p)) {
			if (!reconnect || mono_ns() > until) {
				return false;
			}
			std::this_thread::sleep_for(std::chrono::milliseconds(100));
		}
		return true;
	};
	for (auto &p : phones) {
		if (!open_retry(p)) {
			throw io::InputError(connect, 0, "cannot connect (see above)");
		}
		if (stall) {
			// a fixed receive buffer, as a phone's: Linux would otherwise keep growing it
			// for a socket nobody reads
			const int rb = 65536;
			setsockopt(lsc_fd(p.c), SOL_SOCKET, SO_RCVBUF, &rb, sizeof(rb));
		}
		for (const auto &s : creates) {
			lsc_anchor an{};
			session::copy_str(an.id, sizeof(an.id), s.id.c_str());
			an.position[0] = s.x, an.position[1] = s.y, an.position[2] = s.z;
			an.orientation[0] = 1;
			an.payload_len = std::min(s.payload.size(), sizeof(an.payload));
			std::memcpy(an.payload, s.payload.data(), an.payload_len);
			std::uint32_t seq = 0;
			if (lsc_send_anchor(p.c, &an, &seq) == 0) {
				p.kind.resize(seq + 1, 0);
				p.kind[seq] = 4;
				p.sent++;
			}
		}
	}

	std::unique_ptr<TagRelay> relay;
	if (ble || hid) {
		relay = std::make_unique<TagRelay>(ble, bo, ho);
	}
	const std::int64_t start_ns = mono_ns();
	const std::int64_t deadline_ns =
		start_ns +
		static_cast<std::int64_t>(((trace ? trace->t_last - trace->t_first : duration) /
						   (speed > 0 ? speed : 1e9) +
					   timeout_s) *
					  1e9);
	bool first = true;
	for (auto &p : phones) {
		p.have_ev = p.src->next(p.ev);
		p.t0 = p.have_ev ? p.ev.send_t : 0;
		p.ended = !p.have_ev;
		if (p.ended) {
			p.ended_ns = start_ns;
		}
		first = false;
	}
	(void)first;

	auto anchors_done = [&](const Phone &p) {
		for (const auto &id : waits) {
			bool got = false;
			for (const auto &x : p.anchors) {
				got = got || (id == x.a.id && !x.a.deleted);
			}
			if (!got) {
				return false;
			}
		}
		return true;
	};

	// a pose that answered VIO sample @p s against the world's truth
	auto on_truth = [&](Phone &p, std::uint32_t s) {
		double t, x, y, z, th;
		if (s >= p.truth.size() || !p.src->truth(p.truth[s], t, x, y, z, th) ||
		    p.pose.status == 0) {
			return;
		}
		TruthTrack &g = p.tt;
		const double dx = p.pose.position[0] - x, dy = p.pose.position[1] - y,
			     dz = p.pose.position[2] - z;
		g.t = t - p.t0;
		if (std::isnan(g.x0)) {
			g.x0 = x, g.y0 = y;
		}
		g.pos_err = std::sqrt(dx * dx + dy * dy + dz * dz);
		g.head_err = std::fabs(std::remainder(p.pose.theta - th, 2 * M_PI)) * 180 / M_PI;
		if (p.pose.status == 2) {
			g.errs.push_back(static_cast<float>(g.pos_err));
		}
		if (std::isnan(g.acquire_err) && g.t >= 1.0) {
			g.acquire_err = g.head_err; // the heading a second after the app started
		}
		if (g.fix_s < 0 && g.pos_err < 0.5 && g.head_err < 10) {
			g.fix_from = g.fix_from < 0 ? g.t : g.fix_from;
			if (g.t - g.fix_from >= 0.5) {
				g.fix_s = g.fix_from;
			}
		} else if (g.fix_s < 0) {
			g.fix_from = -1;
		}
	};

	auto on_event = [&](Phone &p, const lsc_event &e, std::int64_t now) {
		switch (e.type) {
		case LSC_EVENT_POSE: {
			p.received++;
			p.last_pose_ns = now;
			const std::uint32_t s = e.u.pose.input_seq;
			if (s != 0 && s <= p.last_input_seq) {
				p.regressions++;
			}
			p.last_input_seq = std::max(p.last_input_seq, s);
			p.pose = e.u.pose;
			p.have_pose = true;
			const int k = s < p.kind.size() ? p.kind[s] : 0;
			if (k == 1) {
				p.rows++;
				on_truth(p, s);
			}
			if (k == 1 && p.csv) {
				lodestone_v1_PoseEstimate m{};
				m.time_us = e.u.pose.time_us;
				m.position.x = e.u.pose.position[0];
				m.position.y = e.u.pose.position[1];
				m.position.z = e.u.pose.position[2];
				m.theta = e.u.pose.theta;
				m.translation.x = e.u.pose.translation[0];
				m.translation.y = e.u.pose.translation[1];
				m.translation.z = e.u.pose.translation[2];
				m.sigma_xy = e.u.pose.sigma_xy;
				m.sigma_z = e.u.pose.sigma_z;
				m.sigma_theta = e.u.pose.sigma_theta;
				m.status = static_cast<lodestone_v1_PoseStatus>(e.u.pose.status);
				m.scale = e.u.pose.scale;
				m.range_seq = e.u.pose.range_seq;
				p.csv->write(session::pose_from_msg(m));
			} else if (k == 3 && s < p.sent_ns.size()) {
				p.latency_ms.push_back(static_cast<float>(
					static_cast<double>(now - p.sent_ns[s]) / 1e6));
			}
			for (auto &x : p.anchors) {
				lsc_beac_to_ar(&p.pose, x.a.position, x.ar);
				x.have_ar = true;
			}
			break;
		}
		case LSC_EVENT_CONTENT: {
			p.content++;
			Anchor *x = nullptr;
			for (auto &y : p.anchors) {
				if (std::strcmp(y.a.id, e.u.anchor.id) == 0) {
					x = &y;
				}
			}
			if (!x) {
				p.anchors.emplace_back();
				x = &p.anchors.back();
			}
			x->a = e.u.anchor;
			if (p.have_pose) {
				lsc_beac_to_ar(&p.pose, x->a.position, x->ar);
				x->have_ar = true;
			}
			if (!quiet) {
				std::fprintf(
					stderr,
					"lodestone phone %d: anchor %s v%u%s at (%.3f, %.3f, %.3f) "
					"in the building\n",
					p.index, x->a.id, x->a.version,
					x->a.deleted ? " deleted" : "", x->a.position[0],
					x->a.position[1], x->a.position[2]);
			}
			break;
		}
		case LSC_EVENT_ERROR:
			p.errors++;
			if (!quiet) {
				std::fprintf(stderr, "lodestone phone %d: server error %d: %s\n",
					     p.index, e.u.error.code, e.u.error.text);
			}
			break;
		case LSC_EVENT_STATS:
			if (p.stats_asked) {
				add(p.server, e.u.stats);
				p.stats_got = true;
			}
			break;
		}
	};

	static const char *const kStates[] = {"initializing", "converging", "tracking", "lost"};
	auto state_name = [&](const Phone &p) -> const char * {
		if (!p.have_pose) {
			return p.sent ? "streaming" : "connecting";
		}
		return p.pose.status >= 0 && p.pose.status <= 3 ? kStates[p.pose.status] : "?";
	};
	auto num = [](double v, const char *fmt) {
		char b[32] = "null";
		if (std::isfinite(v)) {
			std::snprintf(b, sizeof(b), fmt, v);
		}
		return std::string(b);
	};
	auto status_line = [&](const Phone &p) {
		const TruthTrack &g = p.tt;
		char b[512];
		std::snprintf(
			b, sizeof(b),
			"{\"device\":%s,\"state\":\"%s\",\"done\":%s,\"t\":%s,"
			"\"position_err_m\":%s,\"heading_err_deg\":%s,\"ranges\":%llu,"
			"\"poses\":%llu,\"acquisition_err_deg\":%s,\"time_to_fix_s\":%s,"
			"\"location_p80_m\":%s,\"map_version\":%u,\"start_xy\":[%s,%s]}",
			json_str(p.device.empty() ? std::to_string(p.index) : p.device).c_str(),
			state_name(p), p.done ? "true" : "false", num(g.t, "%.2f").c_str(),
			num(g.pos_err, "%.3f").c_str(), num(g.head_err, "%.2f").c_str(),
			static_cast<unsigned long long>(p.sent_range),
			static_cast<unsigned long long>(p.received),
			num(g.acquire_err, "%.2f").c_str(),
			num(g.fix_s >= 0 ? g.fix_s : NAN, "%.2f").c_str(),
			num(g.errs.empty() ? NAN : pct_of(g.errs, 0.8), "%.3f").c_str(),
			p.map_version, num(g.x0, "%.2f").c_str(), num(g.y0, "%.2f").c_str());
		return std::string(b);
	};
	std::int64_t next_status_ns = 0;
	auto write_status = [&](std::int64_t now, bool force) {
		if (status_path.empty() || (!force && now < next_status_ns)) {
			return;
		}
		next_status_ns = now + 200000000;
		const std::string tmp = status_path + ".tmp";
		FILE *f = std::fopen(tmp.c_str(), "w");
		if (!f) {
			return;
		}
		for (const auto &p : phones) {
			std::fprintf(f, "%s\n", status_line(p).c_str());
		}
		std::fclose(f);
		std::rename(tmp.c_str(), status_path.c_str());
	};

	std::vector<pollfd> pfds(phones.size());
	for (;;) {
		const std::int64_t now = mono_ns();
		write_status(now, false);
		bool all_done = true;
		std::int64_t next_due = now + 20000000; // poll at least every 20 ms
		for (auto &p : phones) {
			if (p.done) {
				continue;
			}
			all_done = false;
			if (!p.c) {
				continue;
			}
			// the tag's ranges as they came, unchanged
			lodestone_v1_RangeReport tr{};
			while (relay && !p.ended && lsc_pending(p.c) <= std::size_t{256} * 1024 &&
			       relay->pop(tr)) {
				lsc_range r{};
				r.tag_id = tr.tag_id;
				r.beacon_id = tr.beacon_id;
				r.seq = tr.seq;
				r.range_mm = tr.range_mm;
				r.tag_time_us = tr.tag_time_us;
				r.nlos = tr.quality.nlos;
				std::uint32_t seq = 0;
				if (lsc_send_range(p.c, &r, &seq) < 0) {
					break;
				}
				p.sent_as(seq, 3, now, -1);
				p.sent++;
				p.sent_range++;
				p.last_expect = seq;
			}
			// send what is due
			while (p.have_ev) {
				const std::int64_t due =
					speed > 0 ? start_ns + static_cast<std::int64_t>(
								       (p.ev.send_t - p.t0) /
								       speed * 1e9)
						  : now;
				if (due > now) {
					next_due = std::min(next_due, due);
					break;
				}
				if (lsc_pending(p.c) > std::size_t{256} * 1024) {
					break; // the daemon is pushing back: wait for the socket
				}
				std::uint32_t seq = 0;
				int rc = 0;
				switch (p.ev.kind) {
				case 1: {
					lsc_vio v{};
					lodestone_v1_VioPose m{};
					session::vio_to_msg(p.ev.vio, m);
					v.time_us = m.time_us;
					v.position[0] = m.position.x;
					v.position[1] = m.position.y;
					v.position[2] = m.position.z;
					v.orientation[0] = m.orientation.w;
					v.orientation[1] = m.orientation.x;
					v.orientation[2] = m.orientation.y;
					v.orientation[3] = m.orientation.z;
					v.tracking = static_cast<int>(m.tracking);
					rc = lsc_send_vio(p.c, &v, &seq);
					break;
				}
				case 2: {
					lsc_mag g{};
					lodestone_v1_MagSample m{};
					session::mag_to_msg(p.ev.mag, m);
					g.time_us = m.time_us;
					g.field_ut[0] = m.field_ut.x;
					g.field_ut[1] = m.field_ut.y;
					g.field_ut[2] = m.field_ut.z;
					g.calibrated = m.calibrated ? 1 : 0;
					const float pb[3] = {m.platform_bias_ut.x,
							     m.platform_bias_ut.y,
							     m.platform_bias_ut.z};
					rc = m.has_platform_bias_ut
						     ? lsc_send_mag_biased(p.c, &g, pb, &seq)
						     : lsc_send_mag(p.c, &g, &seq);
					break;
				}
				default: {
					lsc_range r{};
					lodestone_v1_RangeReport m{};
					session::range_to_msg(p.ev.range, p.ev.tag_us, 1, m);
					r.tag_id = m.tag_id;
					r.beacon_id = m.beacon_id;
					r.seq = m.seq;
					r.range_mm = m.range_mm;
					r.tag_time_us = m.tag_time_us;
					r.nlos = m.quality.nlos;
					rc = lsc_send_range(p.c, &r, &seq);
					break;
				}
				}
				if (rc == -ENOBUFS) {
					break;
				}
				if (rc < 0) {
					break; // closed: handled below
				}
				p.sent_as(seq, static_cast<std::uint8_t>(p.ev.kind), now,
					  p.ev.truth);
				p.sent++;
				if (p.ev.kind == 1) {
					p.sent_vio++;
					p.last_expect = seq;
				} else if (p.ev.kind == 2) {
					p.sent_mag++;
				} else {
					p.sent_range++;
					p.last_expect = seq;
				}
				p.have_ev = p.src->next(p.ev);
				if (!p.have_ev) {
					p.ended = true;
					p.ended_ns = now;
				}
			}
			(void)lsc_flush(p.c);
			// finished streaming: wait for the last answers, then ask for the counters
			if (p.ended && !p.stats_asked) {
				const bool answered =
					p.last_input_seq >= p.last_expect ||
					now - std::max(p.last_pose_ns, p.ended_ns) > 1000000000;
				if (answered &&
				    (waits.empty() || anchors_done(p) || now > deadline_ns)) {
					std::uint32_t seq = 0;
					if (lsc_request_stats(p.c, &seq) == 0) {
						p.stats_asked = true;
						p.stats_asked_ns = now;
						(void)lsc_flush(p.c);
					}
				}
			}
			// the stats answer can overtake poses still in the worker: wait for those too
			const bool quiet =
				now - std::max(p.last_pose_ns, p.stats_asked_ns) > 1000000000;
			if (p.stats_asked &&
			    ((p.stats_got && (p.last_input_seq >= p.last_expect || quiet)) ||
			     now - p.stats_asked_ns > 15000000000ll)) {
				lsc_link_stats d{};
				lsc_get_link_stats(p.c, &d);
				add(p.down, d);
				lsc_close(p.c);
				p.c = nullptr;
				p.done = true;
			}
			if (now > deadline_ns && !p.done) {
				if (!quiet) {
					std::fprintf(stderr, "lodestone phone %d: timed out\n",
						     p.index);
				}
				lsc_link_stats d{};
				lsc_get_link_stats(p.c, &d);
				add(p.down, d);
				lsc_close(p.c);
				p.c = nullptr;
				p.done = true;
			}
		}
		if (all_done) {
			break;
		}
		// poll every open phone
		std::size_t n = 0;
		for (auto &p : phones) {
			p.pfd = -1;
			if (p.c && !p.done) {
				short ev = stall && !p.ended ? 0 : POLLIN;
				if (lsc_want_write(p.c)) {
					ev = static_cast<short>(ev | POLLOUT);
				}
				p.pfd = static_cast<int>(n);
				pfds[n++] = {lsc_fd(p.c), ev, 0};
			}
		}
		// Sleep until the next message is due, to the nanosecond: at --speed 10 a phone
		// sends one every 0.6 ms, and a timeout rounded down to whole milliseconds spun.
		const std::int64_t wait_ns = std::max<std::int64_t>(0, next_due - mono_ns());
		if (n > 0) {
			const timespec ts{static_cast<time_t>(wait_ns / 1000000000),
					  static_cast<long>(wait_ns % 1000000000)};
			(void)::ppoll(pfds.data(), n, &ts, nullptr);
		} else if (wait_ns > 0) {
			std::this_thread::sleep_for(std::chrono::nanoseconds(
				std::min<std::int64_t>(wait_ns, 100000000)));
		}
		const std::int64_t t = mono_ns();
		for (auto &p : phones) {
			if (!p.c || p.done) {
				if (!p.done && !p.c && reconnect) {
					p.reconnects++;
					if (!open_retry(p)) {
						p.done = true;
					}
				}
				continue;
			}
			short rev = 0;
			if (p.pfd >= 0) {
				rev = pfds[static_cast<std::size_t>(p.pfd)].revents;
			}
			if (lsc_want_write(p.c) && (rev & POLLOUT)) {
				(void)lsc_flush(p.c);
			}
			// --stall: a hung app reads nothing until it has sent everything
			const bool reading =
				!(stall && !p.ended) && (rev & (POLLIN | POLLHUP | POLLERR));
			int rc = reading ? lsc_read(p.c) : 0;
			lsc_event e;
			while (reading && lsc_next_event(p.c, &e)) {
				on_event(p, e, t);
			}
			if (rc == -EPIPE) {
				lsc_link_stats d{};
				lsc_get_link_stats(p.c, &d);
				add(p.down, d);
				lsc_close(p.c);
				p.c = nullptr;
				if (!reconnect) {
					if (!quiet) {
						std::fprintf(
							stderr,
							"lodestone phone %d: the server closed the "
							"connection\n",
							p.index);
					}
					p.done = true;
				}
			}
		}
	}
	const double elapsed = static_cast<double>(mono_ns() - start_ns) / 1e9;
	write_status(mono_ns(), true);
	std::string truth = "";
	if (world_scenario) {
		truth = ",\"truth\":[";
		for (std::size_t i = 0; i < phones.size(); i++) {
			truth += (i ? "," : "") + status_line(phones[i]);
		}
		truth += "]";
	}

	// summary
	std::uint64_t sent = 0, received = 0, rows = 0, lost = 0, mis = 0, reconnects = 0,
		      errors = 0, sv = 0, sm = 0, sr = 0, dq = 0, dr = 0, content = 0;
	std::vector<float> lat;
	for (auto &p : phones) {
		if (p.csv) {
			p.csv->close();
		}
		sent += p.sent;
		received += p.received;
		rows += p.rows;
		sv += p.sent_vio;
		sm += p.sent_mag;
		sr += p.sent_range;
		lost += p.down.messages_lost + p.server.messages_lost +
			p.server.messages_dropped_queue + p.server.messages_dropped_rate;
		dq += p.server.messages_dropped_queue;
		dr += p.server.messages_dropped_rate;
		mis += p.down.messages_duplicate + p.down.messages_out_of_order + p.regressions +
		       p.server.messages_duplicate + p.server.messages_out_of_order;
		reconnects += p.reconnects;
		errors += p.errors;
		content += p.content;
		lat.insert(lat.end(), p.latency_ms.begin(), p.latency_ms.end());
	}
	std::sort(lat.begin(), lat.end());
	auto pct = [&](double q) {
		if (lat.empty()) {
			return 0.0;
		}
		std::size_t i =
			static_cast<std::size_t>(std::ceil(q * static_cast<double>(lat.size()))) -
			1;
		i = std::min(i, lat.size() - 1);
		return static_cast<double>(lat[i]);
	};
	std::string anchors = "[";
	{
		const Phone &p = phones.front();
		for (std::size_t i = 0; i < p.anchors.size(); i++) {
			const Anchor &x = p.anchors[i];
			char b[512];
			std::snprintf(b, sizeof(b),
				      "%s{\"id\":%s,\"version\":%u,\"owner\":%s,\"deleted\":%s,"
				      "\"beacon\":[%.4f,%.4f,%.4f],\"ar\":",
				      i ? "," : "", json_str(x.a.id).c_str(), x.a.version,
				      json_str(x.a.owner).c_str(), x.a.deleted ? "true" : "false",
				      x.a.position[0], x.a.position[1], x.a.position[2]);
			anchors += b;
			if (x.have_ar) {
				std::snprintf(b, sizeof(b), "[%.4f,%.4f,%.4f]}", x.ar[0], x.ar[1],
					      x.ar[2]);
			} else {
				std::snprintf(b, sizeof(b), "null}");
			}
			anchors += b;
		}
	}
	anchors += "]";
	std::printf(
		"{\"phones\":%d,\"sent\":%llu,\"received\":%llu,\"lost\":%llu,"
		"\"misordered\":%llu,\"latency_p50_ms\":%.3f,\"latency_p99_ms\":%.3f,"
		"\"latency_max_ms\":%.3f,\"latency_samples\":%zu,\"sent_vio\":%llu,"
		"\"sent_mag\":%llu,\"sent_range\":%llu,\"rows\":%llu,\"server_dropped_queue\":%llu,"
		"\"server_dropped_rate\":%llu,\"content\":%llu,\"errors\":%llu,"
		"\"reconnects\":%llu,\"elapsed_s\":%.3f,\"session\":%s,\"anchors\":%s%s%s}\n",
		count, static_cast<unsigned long long>(sent),
		static_cast<unsigned long long>(received), static_cast<unsigned long long>(lost),
		static_cast<unsigned long long>(mis), pct(0.50), pct(0.99),
		lat.empty() ? 0.0 : static_cast<double>(lat.back()), lat.size(),
		static_cast<unsigned long long>(sv), static_cast<unsigned long long>(sm),
		static_cast<unsigned long long>(sr), static_cast<unsigned long long>(rows),
		static_cast<unsigned long long>(dq), static_cast<unsigned long long>(dr),
		static_cast<unsigned long long>(content), static_cast<unsigned long long>(errors),
		static_cast<unsigned long long>(reconnects), elapsed,
		json_str(phones.front().session).c_str(), anchors.c_str(), truth.c_str(),
		relay ? (",\"tag\":" + relay->json()).c_str() : "");
	std::fflush(stdout);
	bool anchors_ok = true;
	for (const auto &p : phones) {
		anchors_ok = anchors_ok && anchors_done(p);
	}
	return anchors_ok ? 0 : 3;
}

} // namespace lodestone::cli
